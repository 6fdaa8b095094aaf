"""How a straight-tube sweep scales to two workers, beside the machine's own two-process
speedup on the same tubes (also in ``casvoice bench``): ``python benchmarks/sweep_workers.py
[--quick]``."""

import sys

from casvoice.bench import bench_workers, format_table, machine

if __name__ == "__main__":
    print(format_table({"machine": machine(), "workers": bench_workers("--quick" in sys.argv)}))
