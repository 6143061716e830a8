#!/usr/bin/python3
"""tools/plot_training.py on a run directory as the trainer writes it, including a last line cut
short by a killed run: both the Fig. 3 layout and --raw-q draw a PNG, and the cut row is dropped."""
import importlib.util
import os
import subprocess
import sys
import tempfile
import unittest

TOOL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tools", "plot_training.py")
EPISODES_HEADER = "episode,env_steps,updates,return,mean_q,final_error,reached,unsafe_steps,sigma,policy_lag,minutes\n"
EVALS_HEADER = ("env_steps,episodes,updates,success_0.01,success_0.02,success_0.05,mean_final_error,"
                "stable_fraction,successful_stable_fraction,minutes\n")


def write_run(root):
    run = os.path.join(root, "run_a")
    os.makedirs(run)
    with open(os.path.join(run, "episodes.csv"), "w") as f:
        f.write(EPISODES_HEADER)
        for e in range(1, 301):
            # Q crosses zero, as a diverging critic's does: the raw view must cope with both signs.
            f.write(f"{e},{150 * e},{150 * e - 100},{-80 + e * 0.1},{-40 + e * 0.3},{0.3 - e * 0.0009},0,1,0.3,10,{e / 60}\n")
        f.write("301,45150,450")  # cut short
    with open(os.path.join(run, "evals.csv"), "w") as f:
        f.write(EVALS_HEADER)
        f.write("25000,166,20000,0.1,0.2,0.3,0.2,0.99,1,2.5\n")
    return run


def write_service_run(root):
    """A poise train run folder: summary.json, the learner's evals.csv (with the critic diagnostics)
    in learner/, and no episodes.csv (the service learner sees no episodes)."""
    run = os.path.join(root, "service")
    os.makedirs(os.path.join(run, "learner"))
    with open(os.path.join(run, "summary.json"), "w") as f:
        f.write("{}\n")
    with open(os.path.join(run, "learner", "evals.csv"), "w") as f:
        f.write(EVALS_HEADER.strip() + ",q_mean,q_p01,q_p99,critic_loss_median,targets_out_of_range,actions_near_bound\n")
        f.write("25012,-1,20000,0.1,0.2,0.3,0.2,0.99,1,2.5,-40,-300,8,60,0.01,0.3\n")
        f.write("50031,-1,45000,0.3,0.4,0.5,0.1,0.99,1,5.0,-45,-350,9,65,0.02,0.25\n")
    return run


class PlotTrainingTest(unittest.TestCase):
    def test_draws_both_layouts_and_drops_a_cut_row(self):
        with tempfile.TemporaryDirectory() as root:
            run = write_run(root)
            for extra in ([], ["--raw-q"]):
                out = os.path.join(root, "fig%d.png" % len(extra))
                subprocess.run([sys.executable, TOOL, run, "--out", out] + extra, check=True, capture_output=True)
                with open(out, "rb") as f:
                    self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")
            spec = importlib.util.spec_from_file_location("plot_training", TOOL)
            tool = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(tool)
            rows = tool.read_csv(os.path.join(run, "episodes.csv"))
            self.assertEqual(len(rows), 300)
            self.assertEqual(rows[-1]["episode"], "300")

    def test_service_run_draws_its_evaluations_and_diagnostics(self):
        with tempfile.TemporaryDirectory() as root:
            run = write_service_run(root)
            out = os.path.join(root, "service.png")
            r = subprocess.run([sys.executable, TOOL, run, write_run(root), "--out", out], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("no episodes.csv", r.stderr)
            with open(out, "rb") as f:
                self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")

    def test_a_folder_that_is_no_run_is_an_error_naming_it(self):
        with tempfile.TemporaryDirectory() as root:
            r = subprocess.run([sys.executable, TOOL, root, "--out", os.path.join(root, "x.png")], capture_output=True, text=True)
            self.assertEqual(r.returncode, 2)
            self.assertIn(root + ": no evals.csv", r.stderr)


if __name__ == "__main__":
    unittest.main()
