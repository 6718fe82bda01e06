#!/usr/bin/env python3
"""rkhs plot on corrupt run folders: each broken summary.json or metrics.csv
is listed in one line naming the file, the run is excluded from the legends' n, nothing prints a
traceback, and a folder with no readable run fails in one line.

    plot_test.py SOURCE_DIR
"""
import importlib.util
import json
import os
import subprocess
import sys
import tempfile

# The interpreter `rkhs plot` would use: one that imports matplotlib (Debian's python3-matplotlib
# is installed for /usr/bin/python3, which need not be the first python3 on PATH).
try:
    import matplotlib  # noqa: F401
except ImportError:
    if os.path.exists("/usr/bin/python3") and os.path.realpath(sys.executable) != os.path.realpath("/usr/bin/python3"):
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    sys.exit("plot_test: no python3 imports matplotlib (install python3-matplotlib)")

source = sys.argv[1]
script = os.path.join(source, "experiments", "plot", "plot_results.py")
spec = importlib.util.spec_from_file_location("plot_results", script)
plot = importlib.util.module_from_spec(spec)
spec.loader.exec_module(plot)

failures = []


def check(condition, what):
    if not condition:
        failures.append(what)


def make_run(exp, name, seed, text=None, summary=None):
    d = os.path.join(exp, name)
    os.makedirs(d)
    s = summary if summary is not None else json.dumps(
        {"status": "complete", "experiment": "e", "params": {"schedule_power": 0.5, "seed": seed},
         "final_mean_return": 10.0 + seed})
    with open(os.path.join(d, "summary.json"), "w") as f:
        f.write(s)
    rows = text if text is not None else "iteration,env_steps,mean_return,eval_return\n" + "".join(
        f"{k},{100 * k},{k + seed},nan\n" for k in range(1, 6))
    with open(os.path.join(d, "metrics.csv"), "w") as f:
        f.write(rows)


with tempfile.TemporaryDirectory() as tmp:
    exp = os.path.join(tmp, "e")
    os.makedirs(exp)
    make_run(exp, "good_0", 0)
    make_run(exp, "good_1", 1)
    make_run(exp, "bad_json", 2, summary='{"status": "complete", "params": ')
    make_run(exp, "bad_cell", 3, text="iteration,env_steps,mean_return\n1,100,5\n2,200,oops\n")
    make_run(exp, "bad_row", 4, text="iteration,env_steps,mean_return\n1,100\n")
    make_run(exp, "no_column", 5, text="iteration,env_steps\n1,100\n")
    make_run(exp, "failed", 6, summary=json.dumps({"status": "failed", "params": {"seed": 6}}))

    runs, broken, incomplete = plot.read_runs(exp)
    check(len(runs) == 2, f"2 readable runs expected, got {len(runs)}")
    check(len(broken) == 4, f"4 broken runs expected, got {broken}")
    check(incomplete == 1, f"1 failed run expected, got {incomplete}")
    expected = [("bad_cell", "metrics.csv:3: column 'mean_return': 'oops' is not a number"),
                ("bad_json", "summary.json: not valid JSON"),
                ("bad_row", "metrics.csv:2: 2 fields, the header has 3"),
                ("no_column", "metrics.csv: missing column mean_return")]
    for (run, fragment), message in zip(expected, broken):
        check(os.path.join(exp, run) in message and fragment in message,
              f"{run}: message {message!r} lacks {fragment!r}")

    r = subprocess.run([sys.executable, script, exp], capture_output=True, text=True)
    check(r.returncode == 0, f"plot exit {r.returncode}: {r.stderr}")
    check("Traceback" not in r.stderr, f"traceback: {r.stderr}")
    check("4 broken run(s) excluded" in r.stderr, f"no broken-run list: {r.stderr}")
    check(os.path.isfile(os.path.join(exp, "plots", "learning_curves.png")), "no learning_curves.png")
    # The legend's n is the number of plotted runs: the groups hold the two good runs only.
    groups = {}
    for s, c in runs:
        groups.setdefault(plot.setting_of(s), []).append((s, c))
    check([len(v) for v in groups.values()] == [2], f"groups {groups.keys()}")

    # --x env_steps writes its own files beside the iteration view.
    r = subprocess.run([sys.executable, script, exp, "--x", "env_steps"], capture_output=True, text=True)
    check(os.path.isfile(os.path.join(exp, "plots", "learning_curves_env_steps.png")),
          f"no learning_curves_env_steps.png: {r.stderr}")
    check(os.path.isfile(os.path.join(exp, "plots", "learning_curves.png")), "iteration view removed")

    # Legends: a step-size sweep reads Delta_k = c k^-p; settings sort numerically.
    check(plot.label_of((("schedule_power", 0.5),), 0.3) == "Δ_k = 0.3·k^-0.5",
          f"label {plot.label_of((('schedule_power', 0.5),), 0.3)!r}")
    check(plot.label_of((("schedule_c", 2.0), ("schedule_power", 1.5))) == "Δ_k = 2·k^-1.5",
          f"label {plot.label_of((('schedule_c', 2.0), ('schedule_power', 1.5)))!r}")
    order = sorted([(("schedule_power", 1.1),), (("schedule_power", 0.3),), (("schedule_power", 0.5),)],
                   key=plot.sort_key)
    check([o[0][1] for o in order] == [0.3, 0.5, 1.1], f"order {order}")
    # Moving averages run over recorded points only (NaN rows stay NaN, do not fill the window).
    ma = plot.moving_average(plot.np.array([1.0, float("nan"), 3.0, float("nan"), 5.0]), 2)
    check(plot.np.isnan(ma[1]) and plot.np.isnan(ma[3]) and list(ma[[0, 2, 4]]) == [1.0, 2.0, 4.0],
          f"moving average {ma}")

    # Runs evaluated with 100 episodes: solved_curves.png and solved.md count the seeds solved
    # and staying solved from summary.json (stays_solved a boolean), the median steps_to_solved.
    solved_exp = os.path.join(tmp, "solved")
    os.makedirs(solved_exp)
    for seed, (steps, stays) in enumerate([(200, True), (400, False), (None, False)]):
        make_run(solved_exp, f"seed_{seed}", seed, summary=json.dumps(
            {"status": "complete", "experiment": "s", "params": {"seed": seed}, "threshold": 3.0,
             "eval_episodes": 100, "steps_to_solved": steps, "stays_solved": stays}),
            text="iteration,env_steps,mean_return,eval_return,eval_greedy_return\n" + "".join(
                f"{k},{100 * k},{k},{k + seed % 2},{k + 1}\n" for k in range(1, 6)))
    r = subprocess.run([sys.executable, script, solved_exp], capture_output=True, text=True)
    check(r.returncode == 0, f"plot exit {r.returncode}: {r.stderr}")
    check(os.path.isfile(os.path.join(solved_exp, "plots", "solved_curves.png")),
          f"no solved_curves.png: {r.stderr}")
    table_path = os.path.join(solved_exp, "plots", "solved.md")
    table = open(table_path).read() if os.path.isfile(table_path) else ""
    check("| all runs | 3 | 2/3 | 300 | 1/3 |" in table, f"solved.md: {table!r}")
    # Fewer than 100 evaluation episodes: no solved view (the criterion does not apply).
    check(not os.path.isfile(os.path.join(exp, "plots", "solved_curves.png")),
          "solved_curves.png for runs without 100-episode evaluations")

    # span_coverage.py: the atoms stop growing at the last iteration they grew; the misses and
    # residuals are averaged over iterations >= --from; runs filtered by params; a folder without
    # the span columns fails in one line.
    span_exp = os.path.join(tmp, "span")
    os.makedirs(span_exp)
    for seed in (0, 1):
        make_run(span_exp, f"seed_{seed}", seed, summary=json.dumps(
            {"status": "complete", "experiment": "sp", "params": {"seed": seed, "m": 10}}),
            text="iteration,env_steps,mean_return,eval_return,num_centers,span_miss_fraction,"
                 "span_residual_mean\n"
                 f"1,100,0,nan,5,0,0.01\n2,200,0,nan,10,0,0.02\n3,300,0,-90,10,{0.2 + seed},0.1\n"
                 f"4,400,0,{-80 - seed},10,0.4,0.3\n")
    make_run(span_exp, "other", 2, summary=json.dumps(
        {"status": "complete", "experiment": "sp", "params": {"seed": 2, "m": 20}}),
        text="iteration,env_steps,mean_return,eval_return,num_centers,span_miss_fraction,"
             "span_residual_mean\n1,100,0,-70,20,0.9,0.9\n")
    span_script = os.path.join(source, "experiments", "plot", "span_coverage.py")
    png = os.path.join(tmp, "span.png")
    r = subprocess.run([sys.executable, span_script, "--from", "3", "--out", png,
                        f"S={span_exp}:m=10"], capture_output=True, text=True)
    check(r.returncode == 0, f"span_coverage exit {r.returncode}: {r.stderr}")
    # Misses: seed 0 (0.2 + 0.4) / 2 = 0.3, seed 1 (1.2 + 0.4) / 2 = 0.8, mean 0.55; residuals
    # (0.1 + 0.3) / 2 = 0.2 both; last evals -80, -81: median -80.5.
    check("| S | 2 | 2 | 10 | 0.550 (runs 0.300-0.800) | 0.200 | -80.5 |" in r.stdout,
          f"span_coverage table: {r.stdout!r}")
    check(os.path.isfile(png), "span_coverage wrote no PNG")
    r = subprocess.run([sys.executable, span_script, f"S={exp}"], capture_output=True, text=True)
    check(r.returncode != 0 and "no complete run matches with the column(s) span_miss_fraction" in r.stderr,
          f"span_coverage on runs without span columns: {r.returncode} {r.stderr!r}")

    # rkhs plot's irl-continuous groups name AIRL's reward form from the run's config.toml when
    # the sweep does not set it (a folder holding log-ratio and shaping runs labels both); other
    # updates and a swept form are left as they are.
    form_exp = os.path.join(tmp, "irl_form")
    for run_id, form in (("airl_default", "log-ratio"), ("airl_swept", "shaping")):
        os.makedirs(os.path.join(form_exp, run_id))
        with open(os.path.join(form_exp, run_id, "config.toml"), "w") as f:
            f.write(f'[irl]\nupdate = "airl"\nairl_reward = "{form}"\n')
    got = plot.irl_setting_of({"update": "airl", "run_id": "airl_default",
                               "params": {"irl_update": "airl", "seed": 0}}, form_exp)
    check(got == (("irl_airl_reward", "log-ratio"), ("irl_update", "airl")), f"airl form: {got}")
    swept = {"update": "airl", "run_id": "airl_swept",
             "params": {"irl_airl_reward": "shaping", "irl_update": "airl", "seed": 0}}
    got = plot.irl_setting_of(swept, form_exp)
    check(got == (("irl_airl_reward", "shaping"), ("irl_update", "airl")), f"swept form: {got}")
    got = plot.irl_setting_of({"update": "functional", "run_id": "airl_default",
                               "params": {"irl_update": "functional", "seed": 0}}, form_exp)
    check(got == (("irl_update", "functional"),), f"functional: {got}")

    # irl_family.py: the final return's mean and fraction of the expert, seeds at >= 0.95, the
    # centres at the last IRL iteration (mean over runs); a folder without the IRL columns fails
    # in one line.
    irl_exp = os.path.join(tmp, "irl")
    os.makedirs(irl_exp)
    for seed, final, centres in ((0, 480.0, 200), (1, 400.0, 400)):
        make_run(irl_exp, f"seed_{seed}", seed, summary=json.dumps(
            {"status": "complete", "experiment": "irl", "params": {"seed": seed},
             "final_mean_return": final, "expert_return": 500.0}),
            text="iteration,env_steps,true_return,reward_centers\n"
                 f"1,100,20,200\n2,200,300,{centres}\n")
    irl_script = os.path.join(source, "experiments", "plot", "irl_family.py")
    png = os.path.join(tmp, "irl.png")
    r = subprocess.run([sys.executable, irl_script, "--out", png, f"F={irl_exp}"],
                       capture_output=True, text=True)
    check(r.returncode == 0, f"irl_family exit {r.returncode}: {r.stderr}")
    # finals 480, 400: mean 440 +- 40, fractions 0.96, 0.8 (mean 0.880), 1 of 2 >= 0.95; centres
    # at the end (200 + 400) / 2 = 300.
    check("| F | 2 | 440.0 +- 40.0 | 0.880 | 1/2 | 300 |" in r.stdout, f"irl_family table: {r.stdout!r}")
    check(os.path.isfile(png), "irl_family wrote no PNG")
    # Negative returns (Acrobot) with --metric eval_return: the last evaluation of each run,
    # -80 and -100 against the expert's -76: fractions 0.95 and 0.76 (mean 0.855), 1 of 2 at
    # >= 0.95.
    neg_exp = os.path.join(tmp, "irl_neg")
    os.makedirs(neg_exp)
    for seed, last in ((0, -80.0), (1, -100.0)):
        make_run(neg_exp, f"seed_{seed}", seed, summary=json.dumps(
            {"status": "complete", "experiment": "irl", "params": {"seed": seed},
             "final_mean_return": -300.0, "expert_return": -76.0}),
            text="iteration,env_steps,true_return,eval_return,reward_centers\n"
                 f"1,100,-400,nan,200\n2,200,-300,-200,200\n3,300,-250,{last},200\n")
    r = subprocess.run([sys.executable, irl_script, "--metric", "eval_return", "--out", png,
                        f"N={neg_exp}"], capture_output=True, text=True)
    check(r.returncode == 0, f"irl_family --metric eval_return exit {r.returncode}: {r.stderr}")
    check("| N | 2 | -90.0 +- 10.0 | 0.855 | 1/2 | 200 |" in r.stdout,
          f"irl_family negative-return table: {r.stdout!r}")
    r = subprocess.run([sys.executable, irl_script, "--out", png, f"S={span_exp}"],
                       capture_output=True, text=True)
    check(r.returncode != 0 and "no complete run matches with the column(s)" in r.stderr,
          f"irl_family on runs without IRL columns: {r.returncode} {r.stderr!r}")

    # compare_methods.py --metric eval_return: each run's evaluated iterations only (NaN rows
    # skipped), linear between them, NaN before a run's first evaluation, its last carried on;
    # the mean and std over the runs. Run a: evaluations -200 at 200 steps, -100 at 300; run b:
    # -300 at 100, -150 at 300. At 250: a -150, b -187.5 -> mean -168.75, std 18.75.
    cm_spec = importlib.util.spec_from_file_location(
        "compare_methods", os.path.join(source, "experiments", "plot", "compare_methods.py"))
    cm = importlib.util.module_from_spec(cm_spec)
    cm_spec.loader.exec_module(cm)
    nan = float("nan")
    runs = [({}, {"env_steps": cm.np.array([100.0, 200.0, 300.0]),
                  "eval_return": cm.np.array([nan, -200.0, -100.0])}),
            ({}, {"env_steps": cm.np.array([100.0, 200.0, 300.0]),
                  "eval_return": cm.np.array([-300.0, nan, -150.0])})]
    mean, sd = cm.curve(runs, "env_steps", cm.np.array([150.0, 250.0, 400.0]), 5, "eval_return")
    check(abs(mean[1] + 168.75) < 1e-12 and abs(sd[1] - 18.75) < 1e-12,
          f"compare_methods eval curve at 250: {mean[1]}, {sd[1]}")
    check(abs(mean[0] + 262.5) < 1e-12, f"compare_methods at 150 (run b only, a not yet evaluated): {mean[0]}")
    check(abs(mean[2] + 125.0) < 1e-12, f"compare_methods after the last evaluations: {mean[2]}")

    only_broken = os.path.join(tmp, "only_broken")
    os.makedirs(only_broken)
    make_run(only_broken, "bad_json", 0, summary="{")
    r = subprocess.run([sys.executable, script, only_broken], capture_output=True, text=True)
    check(r.returncode != 0, "a folder of broken runs exits 0")
    check("Traceback" not in r.stderr, f"traceback: {r.stderr}")
    check(os.path.join(only_broken, "bad_json", "summary.json") in r.stderr, f"file not named: {r.stderr}")

for f in failures:
    print("FAIL:", f)
print(f"plot_test: {len(failures)} failure(s)")
sys.exit(1 if failures else 0)
