"""Translation sizes and times for the paper's specs (prints a table; no assertions).

Run: python benchmarks/bench_ltl.py
Targets: ``F g1 & ... & F g5`` in < 50 ms with exactly 32 states; typical specs in a few ms.
"""

import time

from tlnav_lib.automata import translate
from tlnav_lib.ltl import vacuous_propositions

SPECS = [
    "F g1 & G !obstacle",
    "F g1 & F g2 & F g3",
    "F(g1 & F(g2 & F g3))",
    "F(g1 U (g2 U g3))",
    "G F a & G F b",
    "G F g1 & G F g2 & G !obstacle",
    "F g1 & F g2 & F g3 & F g4 & F g5",
    "F g1 & F g2 & F g3 & F g4 & F g5 & G !obstacle",
    "F g1 & F g2 & F g3 & G !obstacle",
    "F(g1 U (g2 U g3)) & G !obstacle",
    "F(g1 & F(g2 & F g3)) & G !obstacle",
    "G(g1 -> F g2) & G F g3 & G !obstacle",
    "F(g1 & F(g2 & F(g3 & F(g4 & F g5)))) & G !obstacle",
]


def best_of(fn, repeat=7):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    print(f"{'spec':55s} {'states':>6s} {'edges':>6s} {'acc':>4s} {'cosafe':>6s} {'det':>5s} {'ms':>7s}")
    for spec in SPECS:
        t, aut = best_of(lambda: translate(spec))
        print(f"{spec:55s} {aut.num_states:6d} {aut.num_edges:6d} {aut.num_acceptance_sets:4d} "
              f"{str(aut.cosafe):>6s} {str(aut.deterministic):>5s} {1000 * t:7.2f}")
    props = ("obstacle", "g1", "g2", "g3", "g4", "g5", "x1", "x2", "x3", "x4", "x5", "x6")
    t, aut = best_of(lambda: translate("F g1 & F g2 & F g3 & F g4 & F g5", props))
    print(f"5 goals over {len(props)} propositions: {aut.num_states} states, {1000 * t:.2f} ms")
    t0 = time.perf_counter()
    n = 0
    for q in range(aut.num_states):
        for letter in range(1 << len(props)):
            n += len(aut.step(q, letter))
    dt = time.perf_counter() - t0
    steps = aut.num_states * (1 << len(props))
    print(f"step(): {steps} calls in {1000 * dt:.1f} ms ({1e9 * dt / steps:.0f} ns/call)")
    t, vac = best_of(lambda: vacuous_propositions("F(g1 U (g2 U g3))"), repeat=3)
    print(f"vacuous_propositions('F(g1 U (g2 U g3))') = {vac} in {1000 * t:.1f} ms")


if __name__ == "__main__":
    main()
