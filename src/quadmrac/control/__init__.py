"""Controllers: reference models, conversion block, LQR, MRAC, NN-MRAC, RNN-STR."""
