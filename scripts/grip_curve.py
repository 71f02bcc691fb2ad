"""The grip curve: holds reached on the standard route vs the hand grip's moment limit.

For each climber (``quasi-static``: the servo and COM terms as on weld grips; ``balanced``:
the smooth servo of limited grips and the COM-x target over the holding hand; both with the
report's controllers chain4 nprs-gd and csrs-gd, two_arm cem; ``hanging``: the hanging
climber ``hang``, two_arm and chain4; ``mpc``: the model-predictive climber, two_arm and chain4),
``grip_torque`` and seed, one physics climb with the
``hand`` grip (default ``grip_force``). Also the COM-terms ablation of the report's
controllers under the default grip (``com_x_gain = com_y_gain = 0`` against the report's values).

    .venv/bin/python scripts/grip_curve.py --seeds 5 --out results/grip_curve
    .venv/bin/python scripts/grip_curve.py --seeds 2 --first-seed 3 --out results/b --merge results/a/runs.csv
    .venv/bin/python scripts/grip_curve.py --seeds 1 --climbers mpc --agents chain4 --torques 0 0.25 --out results/c

writes ``runs.csv``, ``table.md`` and ``grip_curve.png`` into ``--out`` (and prints the table);
``--merge`` adds the rows of earlier runs (other seeds) to the tables, figure and ``runs.csv``;
``--published FILE`` (a ``table.md`` of an earlier run, or a doc holding that table) adds the
curves of lines with no runs here as that table has them, means over its seeds (the table says
so beside the line, the figure draws them):

    .venv/bin/python scripts/grip_curve.py --seeds 0 --out results/gc --merge results/c/runs.csv \
        --published docs/physics.md
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

TORQUES = (0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 30.0)
REPORT_CONTROLLERS = (("chain4", "nprs-gd"), ("chain4", "csrs-gd"), ("two_arm", "cem"))
LINES = tuple((c, a, ctl) for c in ("quasi-static", "balanced") for a, ctl in REPORT_CONTROLLERS) \
    + (("hanging", "two_arm", "hang"), ("hanging", "chain4", "hang"),
       ("mpc", "two_arm", "mpc"), ("mpc", "chain4", "mpc"))
"""(climber, agent, controller) of every curve; the COM-terms ablation is of the first six."""
ABLATED = LINES[:6]
FIELDS = ("study", "climber", "agent", "controller", "grip_torque", "seed", "holds_reached", "holds_total", "reason",
          "grip_breaks", "peak_grip_moment", "peak_grip_force", "grip_force", "sim_time_s", "wall_time_s")


def run(study: str, climber: str, *, agent_name: str, controller: str, torque: float | None, seed: int) -> dict:
    from stick_mj.commands.climb import climb
    from stick_mj.planning.planner import make_controller
    from stick_mj.planning.sampling import SampleWeights
    from stick_mj.simulation.scene import SceneOptions
    from stick_mj.simulation.servo import PhysicsOptions
    from stick_mj.world.agents import load_agent
    from stick_mj.world.routes import load_route

    agent = load_agent(agent_name)
    overrides = {"com_target": "pivot"} if climber == "balanced" else {}
    physics = PhysicsOptions(smooth=climber != "quasi-static")  # the hanging and MPC climbers: climb's defaults
    if study == "no-com-terms":  # every COM term off: sampling loss, gradient law and mink's ComTask
        end = make_controller("nprs-gd" if controller == "cem" else controller, agent).sample_weights.end
        overrides |= {"com_x_gain": 0.0, "com_y_gain": 0.0, "sample_weights": SampleWeights(end, 0.0, 0.0)}
        physics = PhysicsOptions(smooth=climber == "balanced", com_cost=0.0)
    summary = climb(agent, load_route("standard"), controller, seed=seed,
                    scene_options=SceneOptions(grip="hand", grip_torque=torque),
                    physics_options=physics, controller_overrides=overrides)
    row = {"study": study, "climber": climber, "agent": agent_name, "controller": controller, "seed": seed}
    row |= {k: summary.get(k) for k in FIELDS if k in summary}
    row["grip_torque"] = summary["grip_torque"]
    row["reason"] = summary.get("reason") or ""
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds to run (0 with --merge: only merge)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--merge", type=Path, nargs="*", default=[], help="runs.csv files of other seeds")
    parser.add_argument("--published", type=Path, help="a table.md (or doc) whose curves add the lines not run here")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--climbers", nargs="+", choices=sorted({c for c, _, _ in LINES}),
                        default=sorted({c for c, _, _ in LINES}), help="only these climbers' runs")
    parser.add_argument("--agents", nargs="+", choices=sorted({a for _, a, _ in LINES}),
                        default=sorted({a for _, a, _ in LINES}), help="only these agents' runs")
    parser.add_argument("--torques", nargs="+", type=float, default=list(TORQUES), metavar="N_M",
                        help=f"only these grip_torque values of the curve's ({', '.join(f'{t:g}' for t in TORQUES)})")
    args = parser.parse_args()
    if args.seeds < (0 if args.merge or args.published else 1) or args.workers < 1 or args.first_seed < 0:
        print("grip_curve: --seeds (but for a merge) and --workers must be at least 1, --first-seed at least 0",
              file=sys.stderr)
        return 2
    for t in args.torques:
        if t not in TORQUES:
            print(f"grip_curve: --torques {t:g}: not one of the curve's {', '.join(f'{t:g}' for t in TORQUES)}",
                  file=sys.stderr)
            return 2
    for flag, path in [*(("--merge", p) for p in args.merge), ("--published", args.published)]:
        if path is not None and not path.is_file():
            print(f"grip_curve: {flag} {path}: no such file", file=sys.stderr)
            return 2
    published = published_cells(args.published) if args.published else {}
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    if not args.out.parent.is_dir():
        print(f"grip_curve: --out {args.out}: parent folder does not exist", file=sys.stderr)
        return 2
    chosen = [(c, a, ctl) for c, a, ctl in LINES if c in args.climbers and a in args.agents]
    jobs = [("curve", c, a, ctl, t, s) for c, a, ctl in chosen for t in TORQUES for s in seeds if t in args.torques]
    jobs += [(study, c, a, ctl, None, s) for study in ("com-terms", "no-com-terms") for c, a, ctl in ABLATED
             for s in seeds if (c, a, ctl) in chosen and len(args.torques) == len(TORQUES)]
    rows = []
    try:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = [pool.submit(run, study, c, agent_name=a, controller=ctl, torque=t, seed=s)
                       for study, c, a, ctl, t, s in jobs]
            for k, future in enumerate(as_completed(futures), 1):
                rows.append(future.result())
                print(f"\r{k}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print("\ngrip_curve: interrupted, nothing written", file=sys.stderr)
        return 130
    print(file=sys.stderr)
    for path in args.merge:
        with open(path, newline="") as f:
            rows += [parse(r) for r in csv.DictReader(f)]
    rows.sort(key=lambda r: (r["study"], LINES.index((r["climber"], r["agent"], r["controller"])),
                             r["grip_torque"], r["seed"]))
    args.out.mkdir(exist_ok=True)
    with open(args.out / "runs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    table = tables(rows, published)
    (args.out / "table.md").write_text(table)
    plot(rows, args.out / "grip_curve.png", published)
    print(table, end="")
    return 0


def parse(row: dict) -> dict:
    """A runs.csv row with its numbers read back."""
    out = dict(row)
    for k in ("grip_torque", "peak_grip_moment", "peak_grip_force", "grip_force", "sim_time_s", "wall_time_s"):
        out[k] = float(row[k])
    for k in ("seed", "holds_reached", "holds_total", "grip_breaks"):
        out[k] = int(row[k])
    return out


def published_cells(path: Path) -> dict[tuple[str, str, str], list[str]]:
    """The curve table's lines in ``path`` (a ``table.md``, or a doc holding one): each line's
    cells as printed (``mean (finished/runs)``, ``-`` where not run), the first table that has it."""
    out: dict = {}
    for line in path.read_text().splitlines():
        parts = [p.strip() for p in line.strip().strip("|").split("|")]
        if len(parts) != 2 + len(TORQUES) or len(parts[1].split()) != 2:
            continue
        key = (parts[0], *parts[1].split())
        if key in LINES and key not in out:
            out[key] = parts[2:]
    return out


def _published_mean(cell: str) -> float | None:
    return None if cell == "-" else float(cell.split()[0])


def mean_holds(rows: list[dict]) -> str:
    holds = [r["holds_reached"] for r in rows]
    finished = sum(r["holds_reached"] == r["holds_total"] for r in rows)
    return f"{sum(holds) / len(holds):.1f} ({finished}/{len(rows)})"


def tables(rows: list[dict], published: dict | None = None) -> str:
    curve = [r for r in rows if r["study"] == "curve"]
    published = published or {}
    lines = ["Holds reached of 35, mean over the seeds (finished runs / runs), hand grip, standard route.", "",
             "| climber | agent controller | " + " | ".join(f"{t:g} N m" for t in TORQUES) + " |",
             "|---|---|" + "---|" * len(TORQUES)]
    for c, a, ctl in LINES:
        cells = [[r for r in curve if (r["climber"], r["agent"], r["controller"]) == (c, a, ctl)
                  and r["grip_torque"] == t] for t in TORQUES]
        if any(cells):
            lines.append(f"| {c} | {a} {ctl} | " + " | ".join(mean_holds(x) if x else "-" for x in cells) + " |")
        elif (c, a, ctl) in published:
            lines.append(f"| {c} | {a} {ctl} (published) | " + " | ".join(published[c, a, ctl]) + " |")
    lines += ["", "COM-terms ablation, default hand grip: holds reached (finished), grip breaks, peak grip force (N).",
              "", "| climber | agent controller | report's COM gains | COM gains 0 |", "|---|---|---|---|"]
    for c, a, ctl in ABLATED:
        cells = []
        for study in ("com-terms", "no-com-terms"):
            sel = [r for r in rows if (r["study"], r["climber"], r["agent"], r["controller"]) == (study, c, a, ctl)]
            if not sel:
                cells.append("-")
                continue
            breaks = sum(r["grip_breaks"] for r in sel)
            peak = max(r["peak_grip_force"] for r in sel)
            cells.append(f"{mean_holds(sel)}, {breaks} breaks, {peak:.0f} N")
        lines.append(f"| {c} | {a} {ctl} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, published: dict | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    x = range(len(TORQUES))
    styles = {"quasi-static": ":", "balanced": "--", "hanging": "-", "mpc": "-."}
    for c, a, ctl in LINES:
        sel = [[r["holds_reached"] for r in rows if r["study"] == "curve" and r["climber"] == c
                and (r["agent"], r["controller"]) == (a, ctl) and r["grip_torque"] == t] for t in TORQUES]
        means = [sum(s) / len(s) if s else None for s in sel]
        if not any(sel) and (c, a, ctl) in (published or {}):
            means = [_published_mean(cell) for cell in published[c, a, ctl]]
        if any(m is not None for m in means):  # a limit not run is a gap in its curve
            ax.plot(x, [float("nan") if m is None else m for m in means], styles[c], marker="o",
                    label=f"{c}: {a} {ctl}")
    ax.set_xticks(list(x), [f"{t:g}" for t in TORQUES])
    ax.set_xlabel("grip_torque, N m (hand grip)")
    ax.set_ylabel("holds reached (of 35)")
    ax.set_title("standard route, hand grip, default grip_force")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
