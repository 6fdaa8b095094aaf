"""Run the glottis benchmark (same as ``casvoice bench``): ``python benchmarks/bench_glottis.py``."""

from casvoice.bench import bench_glottis, format_table

if __name__ == "__main__":
    print(format_table(bench_glottis()))
