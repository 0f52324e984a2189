"""A campaign's compile tasks: the parts of a loop (the functions every loop shares, a stack's
laws) compiled ahead of it, for the types the loop calls them with, each loop after its parts.
"""

from __future__ import annotations

from quadmrac.campaign.suite import load_suite
from quadmrac.sim.simulate import simulate_each

QUICK = load_suite("quick").scenarios  # {(condition, trajectory): (scenario, table)}


def test_the_parts_compiled_ahead_are_those_the_loop_calls():
    """compile_parts compiles the shared and law functions for the very types the loop calls
    them with: flying the loop afterwards adds no signature to any of them (else a campaign's
    loop compile would compile them again)."""
    from quadmrac.control.allocation import allocate_into
    from quadmrac.control.stacks import get_stack
    from quadmrac.sensing.sense import measurement_into, reads_only_at_ticks, sense
    from quadmrac.sim.simulate import compile_parts
    from quadmrac.sim.step import advance
    from quadmrac.world.world import world_measure, world_rotors, world_step

    st = get_stack("mrac", "tuned")
    fns = [sense, measurement_into, reads_only_at_ticks, world_step, world_measure, world_rotors, advance,
           allocate_into, st.position.tick, st.position.log_into, st.attitude.tick]
    sc = QUICK[("ideal", "helical")][0]
    compile_parts(sc, "mrac", "tuned", laws=True, shared=True, sensing_loop=True)
    before = [set(f.signatures) for f in fns]
    assert all(before)
    simulate_each([sc, QUICK[("vio", "helical")][0]], "mrac", duration=0.2, profile="tuned",
                  sensing_loop=True)
    assert [set(f.signatures) for f in fns] == before


def test_compile_tasks_shared_first_then_laws_then_each_loop_after_its_parts():
    """The campaign's compile tasks: one for the shared functions (highest priority), one per
    stack for its laws, and each loop's waiting for both (its first argument)."""
    from quadmrac.campaign import engine

    class Client:
        def __init__(self):
            self.calls = []

        def submit(self, fn, *args, key, priority, pure):
            self.calls.append((key, fn, args, priority))
            return key

    plain, sensed = QUICK[("ideal", "helical")][0], QUICK[("vio", "helical")][0]
    need = [("nnmrac-online", "tuned", True), ("lqr", "tuned", False)]
    loops = {need[0]: (sensed, "nnmrac-online", "tuned"), need[1]: (plain, "lqr", "tuned")}
    c = Client()
    out = engine._compile_tasks(c, need, loops, 1, "tok")
    keys = [k for k, *_ in c.calls]
    assert keys == ["quadmrac-compile-shared-1-tok",
                    "quadmrac-compile-laws-nnmrac-online-tuned-1-tok",
                    "quadmrac-compile-nnmrac-online-tuned-1-tok",
                    "quadmrac-compile-laws-lqr-tuned-0-tok", "quadmrac-compile-lqr-tuned-0-tok"]
    prio = {k: p for k, _, _, p in c.calls}
    assert prio[keys[0]] > prio[keys[1]] > prio[keys[3]] > prio[keys[2]] > prio[keys[4]]
    assert c.calls[0][2] == (sensed, "nnmrac-online", "tuned", False, True)  # shared, sensing
    for loop_key, key in zip(need, (keys[2], keys[4])):
        _, fn, args, _ = next(call for call in c.calls if call[0] == key)
        assert fn is engine._after and args[1] is engine.compile_loop
        assert args[0] == (keys[0], f"quadmrac-compile-laws-{key[17:]}")  # waits for its parts
        assert out[loop_key] == key
    assert engine._compile_tasks(c, [], {}, 1, "tok") == {}
