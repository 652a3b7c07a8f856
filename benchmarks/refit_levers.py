"""Three levers on the chapter-3 refits that change the learner more than its training budget does, measured on the
same data as ``benchmarks/onpolicy_refit_seeds.py`` (one on-policy pair's training data after iteration ``k``, robot-
autonomous tests from the same seeded starts):

* ``--lever gp``: an exact Gaussian-process policy instead of the MLP heads (GPyTorch; one GP per action dimension,
  an ARD RBF kernel on the states standardised as the registry's policy standardises them, its hyperparameters by the
  marginal likelihood from one fixed start). It has no random initialisation, so its policy is a function of its
  data by construction (one fit, no fit seeds); the question is how good that function is. Its lengthscales say which
  state coordinates it uses.
* ``--lever pca``: the registry's policy (its fit seeds) on the standardised states projected onto their principal
  directions, dropping the directions whose variance is below ``--rel`` of the largest (the arm's joint angles and
  its tcp position are one 3-D manifold in 9 coordinates: does removing the near-constant combinations, along which a
  fit extrapolates freely, stop the coin flips?).
* ``--lever median``: the registry's ensemble (its fit seeds), acting on the per-dimension median of its heads
  instead of their mean (section 3.4.2 forms the mean): is a failing fit one or two heads that pull the mean away?

    .venv/bin/python benchmarks/refit_levers.py studies/ch3_aperture_v1_refit_data/results/BC/seed0 --iter 5 \\
        --lever gp --json benchmarks/results/refit_levers/aperture_BC_s0_gp.json

None is a registry option: the changelog (2026-12-25, "Chapter 3's refits with a Gaussian-process policy, and with
projected states") says what they measured and why.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from onpolicy_refit_seeds import refit_setup  # noqa: E402


class GPPolicy:
    """An exact GP per action dimension (ARD RBF + noise), hyperparameters by the marginal likelihood (Adam from
    lengthscale 1, signal variance 1, noise std 0.3 in standardised units); ``act`` is the posterior mean."""

    def __init__(self, input_std_floor: float = 0.0, steps: int = 200, lr: float = 0.05):
        self.floor, self.steps, self.lr = input_std_floor, steps, lr

    def fit(self, states: np.ndarray, actions: np.ndarray) -> GPPolicy:
        import gpytorch
        import torch

        from bdi_ppl.models.scaling import Scaler

        self.x_scaler, self.y_scaler = Scaler.fit(states, self.floor), Scaler.fit(actions)
        x = torch.as_tensor(self.x_scaler.transform(states), dtype=torch.float64)
        y = torch.as_tensor(self.y_scaler.transform(actions), dtype=torch.float64).T.contiguous()  # [D, N]
        d, q = y.shape[0], x.shape[1]
        batch = torch.Size([d])

        class Exact(gpytorch.models.ExactGP):
            def __init__(self, likelihood):
                super().__init__(x.expand(d, *x.shape), y, likelihood)
                self.mean = gpytorch.means.ZeroMean(batch_shape=batch)
                self.cov = gpytorch.kernels.ScaleKernel(gpytorch.kernels.RBFKernel(ard_num_dims=q, batch_shape=batch),
                                                        batch_shape=batch)

            def forward(self, z):
                return gpytorch.distributions.MultivariateNormal(self.mean(z), self.cov(z))

        lik = gpytorch.likelihoods.GaussianLikelihood(batch_shape=batch).double()
        model = Exact(lik).double()
        model.cov.base_kernel.lengthscale = torch.ones(d, 1, q, dtype=torch.float64)
        model.cov.outputscale = torch.ones(d, dtype=torch.float64)
        lik.noise = torch.full((d, 1), 0.09, dtype=torch.float64)
        model.train(), lik.train()
        opt = torch.optim.Adam(model.parameters(), lr=self.lr)
        mll = gpytorch.mlls.ExactMarginalLogLikelihood(lik, model)
        with gpytorch.settings.fast_computations(False, False, False):  # Cholesky, not CG: exact and deterministic
            for _ in range(self.steps):
                opt.zero_grad()
                loss = -mll(model(*model.train_inputs), y).sum()
                loss.backward()
                opt.step()
        with torch.no_grad():
            self.lengthscales = model.cov.base_kernel.lengthscale.squeeze(1).numpy()  # [D, Q]
            self.outputscale = model.cov.outputscale.numpy()  # [D]
            noise = lik.noise.squeeze(-1)
            k = model.cov(x.expand(d, *x.shape)).to_dense() + noise[:, None, None] * torch.eye(x.shape[0],
                                                                                              dtype=x.dtype)
            chol = torch.linalg.cholesky(k)
            self.alpha = torch.cholesky_solve(y.unsqueeze(-1), chol).squeeze(-1).numpy()  # [D, N]
            self.noise_std = noise.sqrt().numpy()
        self.x = x.numpy()
        return self

    def reset(self, rng=None) -> None:
        """A deterministic policy: nothing to draw."""

    def act(self, state: np.ndarray) -> np.ndarray:
        z = self.x_scaler.transform(np.asarray(state, dtype=np.float64)[None])[0]
        r2 = (((self.x[None] - z) / self.lengthscales[:, None, :]) ** 2).sum(-1)  # [D, N]
        mean = (self.outputscale[:, None] * np.exp(-0.5 * r2) * self.alpha).sum(-1)
        return self.y_scaler.inverse(mean[None])[0]


class MedianPolicy:
    """A fitted ensemble that acts on the per-dimension median of its heads."""

    def __init__(self, inner):
        self.inner = inner

    def fit(self, states: np.ndarray, actions: np.ndarray, groups=None) -> MedianPolicy:
        self.inner.fit(states, actions, groups=groups)
        return self

    def reset(self, rng=None) -> None:
        self.inner.reset(rng)

    def act(self, state: np.ndarray) -> np.ndarray:
        heads = self.inner.heads_predict(np.asarray(state, dtype=np.float64)[None])[:, 0]  # [H, D]
        return self.inner._snap(np.median(heads, axis=0))


class ProjectedPolicy:
    """``inner`` fitted on the standardised states' principal components, those with variance ≥ ``rel`` of the
    largest."""

    def __init__(self, inner, rel: float, input_std_floor: float = 0.0):
        self.inner, self.rel, self.floor = inner, rel, input_std_floor

    def fit(self, states: np.ndarray, actions: np.ndarray, groups=None) -> ProjectedPolicy:
        from bdi_ppl.models.scaling import Scaler

        self.scaler = Scaler.fit(states, self.floor)
        z = self.scaler.transform(states)
        _, sv, vt = np.linalg.svd(z - z.mean(axis=0), full_matrices=False)
        self.variances = sv**2 / max(float(np.max(sv**2)), 1e-300)  # relative to the largest
        self.basis = vt[self.variances >= self.rel].T
        self.inner.fit(self._project(states), actions, groups=groups)
        return self

    def _project(self, states: np.ndarray) -> np.ndarray:
        return self.scaler.transform(np.atleast_2d(states)) @ self.basis

    def reset(self, rng=None) -> None:
        self.inner.reset(rng)

    def act(self, state: np.ndarray) -> np.ndarray:
        return self.inner.act(self._project(state)[0])


def main(argv: list[str] | None = None) -> list[dict]:
    from bdi_ppl.config import parse_overrides
    from bdi_ppl.loops.common import evaluate_policy
    from bdi_ppl.models.ensemble import EnsemblePolicy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pair", type=Path, help="a chapter-3 pair's folder, results/<method>/seed<k>")
    ap.add_argument("--iter", type=int, required=True, help="refit on the data after this iteration")
    ap.add_argument("--lever", choices=["gp", "pca", "median"], required=True)
    ap.add_argument("--rel", type=float, default=1e-3, help="pca: the relative variance below which a direction goes")
    ap.add_argument("--fit-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5],
                    help="pca, median: the policy's seeds")
    ap.add_argument("--test", type=int, default=30, help="autonomous test episodes per fit")
    ap.add_argument("--test-seed", type=int, default=123)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="pca, median: override one of the method's hyperparameters (a TOML literal)")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH", help="also write the rows to PATH")
    args = ap.parse_args(argv)
    if not (args.rel > 0 and math.isfinite(args.rel)):
        ap.error(f"--rel must be a positive number; got {args.rel}")
    row, data, kw, env = refit_setup(args.pair, args.iter, parse_overrides(args.set))
    rows = []
    for s in ([None] if args.lever == "gp" else args.fit_seeds):
        t0 = time.process_time()
        if args.lever == "gp":
            pi = GPPolicy(kw["input_std_floor"]).fit(data.states, data.actions)
            extra = {"lengthscales": np.round(pi.lengthscales, 3).tolist(), "noise_std": pi.noise_std.round(4).tolist()}
        elif args.lever == "pca":
            pi = ProjectedPolicy(EnsemblePolicy(**{**kw, "seed": s}), args.rel, kw["input_std_floor"])
            pi.fit(data.states, data.actions, groups=data.episode)
            extra = {"kept": int(pi.basis.shape[1]), "relative_variances": np.round(pi.variances, 7).tolist()}
        else:
            if kw["heads"] < 3:
                raise SystemExit(f"--lever median needs an ensemble; {row['method']} has {kw['heads']} head(s)")
            pi = MedianPolicy(EnsemblePolicy(**{**kw, "seed": s})).fit(data.states, data.actions, groups=data.episode)
            extra = {}
        fit_cpu = time.process_time() - t0
        ev = evaluate_policy(env, pi, args.test, np.random.default_rng(args.test_seed))
        rows.append({"fit_seed": s, "success": ev.success_rate, "terminations": ev.terminations, **extra,
                     "fit_cpu_s": fit_cpu, "cpu_s": time.process_time() - t0})
        print(json.dumps(rows[-1]), flush=True)
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"pair": str(args.pair), "method": row["method"], "iter": args.iter,
                                             "lever": args.lever, "rel": args.rel, "test": args.test,
                                             "test_seed": args.test_seed, "set": args.set,
                                             "transitions": data.num_transitions, "rows": rows}, indent=1) + "\n")
    print(f"{row['method']} iteration {args.iter}, lever {args.lever}: success {[r['success'] for r in rows]}")
    return rows


if __name__ == "__main__":
    main()
