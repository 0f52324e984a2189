"""Networks, their training (LM, NARX, online rules) and the shipped weights."""
