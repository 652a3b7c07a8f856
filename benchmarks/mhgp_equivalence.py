"""MHGP before and after a change: the same fits at a reference git commit and in this checkout, compared bit for bit.

Each case fits an MHGP through its public API only (``MHGP(...)``, ``fit``, ``elbo``, ``posterior``, ``predict``,
``as_policy``, the module's ``state_dict``), so the same dump runs against any commit's package:

* ``c1_700_m{2,5,10}``: the N = 700 cells of thesis Table C.1 (``mhgp_fit.wall_demos``, the model's defaults);
* ``wall_complex_2500``: the registry's MHGP-BDI model (``methods.build_method``) on clean ``wall_complex``
  demonstrations, thinned to ≈ 2,500 rows, one assignment per demonstration, then a continued fit on more rows;
* ``two_routes``: the registry's mixture on the two-route check (``bdi_ppl.envs.two_routes``), and its outcomes;
* small cases for the other code paths: the thesis's configuration, a homoscedastic model, the Adam M-step,
  ``PyroSample`` priors (the hyper-guide), ``warm_start="best"`` with two restarts.

Recorded per case: the bound after each loop, ``elbo()``, the restart bounds and start names, every module
parameter and buffer, q(Z) and q(v), the predictive (means, variances, selected component, disturbance) at test
states, and a 30-step policy rollout. Two runs are equivalent when every array is equal bit for bit.

    .venv/bin/python benchmarks/mhgp_equivalence.py --ref 5cb1d94                # both sides, then compare
    .venv/bin/python benchmarks/mhgp_equivalence.py --ref 5cb1d94 --cases two_routes small
    .venv/bin/python benchmarks/mhgp_equivalence.py --dump OUT.npz                # this checkout only

``--ref COMMIT`` checks the commit out into a temporary git worktree and runs the dump there with that commit's
``bdi_ppl`` first on ``sys.path`` (this file's data helpers stay this checkout's); each side runs in its own
process. A side whose ``.npz`` already exists in ``--work`` is reused, so a long reference run is done once.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASE_GROUPS = {"c1": ["c1_700_m2", "c1_700_m5", "c1_700_m10"], "wall_complex": ["wall_complex_2500"],
               "two_routes": ["two_routes"], "small": ["thesis", "homoscedastic", "adam", "priors", "best_restarts"]}


def _record(out: dict, name: str, model, S_test: np.ndarray) -> None:
    """Everything a fit determines, as numpy arrays under ``name/...``."""
    import torch

    out[f"{name}/history"] = np.asarray(model.history, dtype=np.float64)
    out[f"{name}/elbo"] = np.asarray(model.elbo())
    out[f"{name}/restart_bounds"] = np.asarray(model.restart_bounds, dtype=np.float64)
    out[f"{name}/start_names"] = np.asarray(",".join(model.start_names))
    for key, value in model.state_dict().items():
        if torch.is_tensor(value):
            out[f"{name}/param/{key}"] = value.detach().cpu().numpy()
    guide = model.hyper_guide()
    if guide is not None:
        for key, value in guide.state_dict().items():
            out[f"{name}/hyper_guide/{key}"] = value.detach().cpu().numpy()
    post = model.posterior()
    for field in ("resp", "beta_a", "beta_b", "f_mean", "f_var", "g_mean", "g_var"):
        if getattr(post, field, None) is not None:
            out[f"{name}/posterior/{field}"] = np.asarray(getattr(post, field))
    pred = model.predict(S_test)
    for field in ("mean", "var", "action", "selected", "disturbance"):
        out[f"{name}/predict/{field}"] = np.asarray(getattr(pred, field))
    policy = model.as_policy()
    if hasattr(policy, "reset"):
        policy.reset(np.random.default_rng(0))
    x, path = S_test[0].copy(), []
    for _ in range(30):
        x = x + np.asarray(policy.act(x), dtype=np.float64)
        path.append(x.copy())
    out[f"{name}/rollout"] = np.asarray(path)


def _wall_complex(n_target: int, seed: int = 0):
    """Clean expert demonstrations of ``wall_complex`` (whole demonstrations until ≈ ``n_target`` rows)."""
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert
    from bdi_ppl.envs.rollout import collect

    env = make_task("wall_complex")
    rng = np.random.default_rng(seed)
    expert = make_expert(env, rng)
    demos = collect(env, expert, 10, rng)
    while demos.states.shape[0] < n_target:
        demos = demos.concat(collect(env, expert, 10, rng))
    return demos


def run_case(case: str) -> dict:
    """Fit ``case`` and return its record (see the module docstring)."""
    import gpytorch
    import pyro.distributions as dist
    import torch
    from pyro.nn import PyroSample

    from bdi_ppl.models import MHGP

    sys.path.insert(0, str(HERE))
    out: dict = {}
    if case.startswith("c1_700_m"):
        from mhgp_fit import wall_demos

        S, A = wall_demos(700, 0)
        model = MHGP(int(case.rsplit("m", 1)[1]), seed=0).fit(S, A)
        _record(out, case, model, S[::70])
    elif case == "wall_complex_2500":
        from bdi_ppl.methods import build_method

        demos = _wall_complex(2500)
        episodes = np.unique(demos.episode)
        first = demos.select(demos.episode < episodes[len(episodes) * 3 // 4])  # Algorithm 4: D grows
        method = build_method("disturbance", "MHGP-BDI")
        rng = np.random.default_rng(0)
        method.fit(first, rng)
        _record(out, f"{case}/first", method.model, first.states[::100])
        method.fit(demos, rng)  # continues from the first fit (continue_fits)
        _record(out, f"{case}/continued", method.model, demos.states[::100])
    elif case == "two_routes":
        from bdi_ppl.envs.two_routes import two_routes_demos, two_routes_outcome

        S, A, E = two_routes_demos(seed=0, episodes=True)
        for fs in range(2):
            model = MHGP(num_components=3, seed=fs, warm_start=True, warm_lengthscales=(1.0, 0.1),
                         episode_gate=True).fit(S, A, groups=E)
            _record(out, f"{case}/fit{fs}", model, S[::20])
            ends = [two_routes_outcome(model.as_policy().act, s) for s in [(0.0, 0.0), (0.0, 0.02), (0.0, -0.02)]]
            out[f"{case}/fit{fs}/outcomes"] = np.asarray(",".join(ends))
        cold = MHGP.thesis_defaults(num_components=3, seed=0).fit(S, A)
        _record(out, f"{case}/thesis", cold, S[::20])
    else:
        rng = np.random.default_rng(1)
        S = rng.uniform(0, 6, (300, 1))
        A = np.where(rng.random((300, 1)) < 0.5, np.sin(S), -np.sin(S)) + 0.05 * rng.normal(size=(300, 1))
        if case == "thesis":
            model = MHGP.thesis_defaults(num_components=2, seed=0, max_iter=6)
        elif case == "homoscedastic":
            model = MHGP(num_components=3, heteroscedastic=False, seed=0, max_iter=6)
        elif case == "adam":
            model = MHGP(num_components=2, seed=0, max_iter=6, optimizer="adam", m_steps=5)
        elif case == "priors":
            model = MHGP(num_components=2, seed=0, max_iter=6, kernel=gpytorch.kernels.MaternKernel(nu=2.5))
            model.beta = PyroSample(dist.Gamma(torch.tensor(2.0, dtype=torch.float64), 0.1))
            model.kernel_f[0].raw_lengthscale = PyroSample(
                dist.Normal(torch.zeros(1, 1, dtype=torch.float64), 0.3).to_event(2))
        elif case == "best_restarts":
            model = MHGP(num_components=2, seed=0, max_iter=5, warm_start="best", restarts=2)
        else:
            raise ValueError(f"case must be one of {sum(CASE_GROUPS.values(), [])}; got {case!r}")
        model.fit(S, A)
        _record(out, case, model, np.linspace(0, 6, 7)[:, None])
    return out


def dump(path: Path, cases: list[str]) -> None:
    """Run ``cases`` with whatever ``bdi_ppl`` is first on ``sys.path`` and save their records to ``path``."""
    import bdi_ppl

    out: dict = {}
    for case in cases:
        t0 = time.perf_counter()
        out.update(run_case(case))
        print(f"{case}: {time.perf_counter() - t0:.1f} s ({bdi_ppl.__file__})", file=sys.stderr, flush=True)
    np.savez(path, **out)


def compare(ref: Path, new: Path) -> list[str]:
    """Keys whose arrays differ (or exist on one side only), one line each; empty when bit-identical."""
    a, b = np.load(ref), np.load(new)
    lines = []
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            lines.append(f"{key}: only in {'new' if key not in a.files else 'ref'}")
            continue
        x, y = a[key], b[key]
        same = x.shape == y.shape and x.dtype == y.dtype and (
            x.tobytes() == y.tobytes() if x.dtype.kind in "fc" else np.array_equal(x, y))
        if not same:
            diff = float(np.max(np.abs(x - y))) if x.shape == y.shape and x.dtype.kind in "fc" else float("nan")
            lines.append(f"{key}: differs (shape {x.shape} vs {y.shape}, max |diff| {diff:.3g})")
    return lines


def _side(python_path: Path, out: Path, cases: list[str]) -> None:
    env = {**os.environ, "PYTHONPATH": str(python_path), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--dump", str(out), "--cases", *cases]
    subprocess.run(cmd, env=env, check=True)


def main(argv: list[str] | None = None) -> list[str]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ref", help="the git commit to compare this checkout against")
    ap.add_argument("--cases", nargs="+", default=list(CASE_GROUPS),
                    help=f"case groups or cases: {', '.join(CASE_GROUPS)} (default: all)")
    ap.add_argument("--work", default=str(HERE / "results" / "equivalence"), help="where the .npz dumps go")
    ap.add_argument("--dump", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    cases = [c for item in args.cases for c in CASE_GROUPS.get(item, [item])]
    if args.dump:
        dump(Path(args.dump), cases)
        return []
    if not args.ref:
        ap.error("--ref COMMIT is required (or --dump OUT)")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.ref], check=True,
                            capture_output=True, text=True).stdout.strip()
    tag = "-".join(args.cases)
    ref_out = work / f"ref_{commit}_{tag}.npz"
    new_out = work / f"new_{tag}.npz"
    if not ref_out.exists():
        with tempfile.TemporaryDirectory() as tmp:
            tree = Path(tmp) / "ref"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit], check=True,
                           capture_output=True)
            try:
                _side(tree, ref_out, cases)
            finally:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=False)
    _side(ROOT, new_out, cases)
    lines = compare(ref_out, new_out)
    n = len(np.load(new_out).files)
    if lines:
        print(f"{len(lines)} of {n} arrays differ from {commit}:")
        print("\n".join(lines))
    else:
        print(f"all {n} arrays bit-identical to {commit} ({', '.join(cases)})")
    return lines


if __name__ == "__main__":
    sys.exit(1 if main() else 0)
