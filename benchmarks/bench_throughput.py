"""Throughput of the bench runner: the same jobs on a LocalCluster of 1 and of 2 workers.

Run: python benchmarks/bench_throughput.py | tail -1 > data/bench/throughput/result.json
(the last line printed is the JSON; data/bench/throughput/README.md has the committed numbers).
"""
import json

from tlnav_lib.apps import bench
from tlnav_lib.io.paths import data_path

if __name__ == '__main__':
    tasks = bench.generate_tasks(data_path("maps", "movingai", "ost003d.map"), 8, goals=2, seed=7, min_spacing=20)
    jobs = bench.make_jobs(tasks, ["ltl-milp"])
    out = {}
    for n in (1, 2):
        with bench.open_client(workers=n) as c:
            c.wait_for_workers(n)
            c.run(lambda: __import__("tlnav_lib.tracking.milp") and None)  # warm: cvxpy imported on every worker
            rep = bench.run_jobs(jobs, f"/tmp/tp/w{n}", client=c)
            out[n] = {"wall_s": rep.wall_s, "rows": rep.submitted, "failed": rep.failed,
                      "cpu_s": sum(r["total_s"] for r in rep.rows)}
            print(n, out[n], flush=True)
    out["speedup"] = out[1]["wall_s"] / out[2]["wall_s"]
    print(json.dumps(out))
