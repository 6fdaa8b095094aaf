"""A coupled regime map from the shell (set 2, p_sub × tube length, 50 × 50, neighbour-seeded,
2 workers) against the issue's 60 s, and its share of the machine's two-process speedup (also
in ``casvoice bench``): ``python benchmarks/map_speed.py [--quick]``."""

import sys

from casvoice.bench import bench_map, format_table, machine

if __name__ == "__main__":
    print(format_table({"machine": machine(), "map": bench_map("--quick" in sys.argv)}))
