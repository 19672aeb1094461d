"""Fitting: the MAP with optimistix, then the posterior with emcee around it.

The MAP uses ``optimistix.BFGS``. The objective (negative log posterior) is smooth and cheap
with an exact gradient from autodiff, it has only eight parameters, and it is not a sum of
squares (the negative-binomial and Poisson terms are not residuals), so Gauss-Newton and
Levenberg-Marquardt do not apply; BFGS builds an 8x8 inverse-Hessian approximation for next to
nothing and converges superlinearly, where Newton would need a Hessian per step and Nelder-Mead
would ignore the gradient. The start is the prior median with k and beta from a log-log
least-squares line through the counts, so the optimiser starts near the answer. With ring radii,
ring_scale and ring_growth start at the best point of a grid of the ring term: the found rings
are aligned with the pattern's (glassfrac.calibrate._model), so the ring term has a local
maximum wherever the scale moves the found rings by a whole ring index, and BFGS from the prior
median could climb the wrong one.

The posterior uses ``emcee.EnsembleSampler`` with ``vectorize=True`` over a jit-compiled
``vmap`` of the log posterior, so one call evaluates every walker. Walkers start in a small
Gaussian ball around the MAP shaped by the Laplace covariance (inverse Hessian), drawn from a
``numpy.random.Generator`` seeded from ``seed``; emcee's own moves are seeded from the same
seed through its ``State.random_state`` (it would otherwise use numpy's global state).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._errors import GlassfracError
from ..materials import GlassfracWarning
from ._model import (
    _INDEX,
    PARAMETER_NAMES,
    PARAMETERS,
    ObservationData,
    _ring_log_lik,
    log_prior,
    log_posterior,
    log_posterior_active_batch,
    natural_values,
    to_unconstrained,
)

__all__ = ["MapResult", "Posterior", "fit_map", "sample_posterior", "ChainTooShortWarning"]


class ChainTooShortWarning(GlassfracWarning):
    """The chain is shorter than 50 autocorrelation times: its diagnostics are unreliable."""


@dataclasses.dataclass
class MapResult:
    """The MAP on the unconstrained scale, its natural values, and the Laplace covariance."""

    u: np.ndarray
    values: dict[str, float]
    log_posterior: float
    covariance: np.ndarray  # of u, the sampler target's, from BFGS's inverse-Hessian estimate
    steps: int
    converged: bool


@dataclasses.dataclass
class Posterior:
    """emcee's output: flat thinned samples (natural scale) and the chain's diagnostics."""

    samples: dict[str, np.ndarray]  # name -> (S,)
    u_samples: np.ndarray  # (S, 8)
    log_prob: np.ndarray  # (S,)
    acceptance_fraction: float
    autocorr_time: dict[str, float]
    ess: dict[str, float]
    walkers: int
    steps: int
    burn: int
    thin: int
    warnings: list[str]

    def diagnostics(self) -> dict[str, Any]:
        return {
            "sampler": "emcee.EnsembleSampler (stretch move)",
            "walkers": self.walkers,
            "steps": self.steps,
            "burn_in": self.burn,
            "thin": self.thin,
            "acceptance_fraction": self.acceptance_fraction,
            "autocorr_time": self.autocorr_time,
            "ess": self.ess,
            "warnings": list(self.warnings),
        }


def _objective(u, data):
    # The MAP of the natural parameters: no Jacobian term.
    return -log_posterior(u, data, jacobian=False)


@eqx.filter_jit
def _solve(u0, data, rtol, atol, max_steps):
    solver = optx.BFGS(rtol=rtol, atol=atol)
    sol = optx.minimise(_objective, solver, u0, args=data, max_steps=max_steps, throw=False)
    info = sol.state.f_info
    # BFGS's own inverse-Hessian estimate at the optimum: it only shapes the walkers' starting
    # ball, and taking it from the solver spares a second compiled program (a Hessian or a
    # gradient of the model), which costs more than the whole fit on a busy machine.
    return (sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"], -info.f,
            info.hessian_inv.as_matrix())


def _target_covariance(u: np.ndarray, hessian_inv: np.ndarray) -> np.ndarray:
    """The Laplace covariance of the sampler's target from the MAP objective's inverse Hessian:
    the target adds log|d natural / du|, whose curvature is zero for log transforms and
    ``-2 s (1 - s)`` (s = sigmoid(u)) for logit ones."""
    hess = np.linalg.inv(0.5 * (hessian_inv + hessian_inv.T))
    for i, p in enumerate(PARAMETERS):
        if p.transform == "logit":
            s = 1.0 / (1.0 + math.exp(-u[i]))
            hess[i, i] += 2.0 * s * (1.0 - s)
    return np.linalg.inv(0.5 * (hess + hess.T))


def _initial_guess(data: ObservationData) -> np.ndarray:
    values = {}
    mask = np.asarray(data.radial_mask) > 0
    n = np.asarray(data.n_radial)[mask]
    vs = np.asarray(data.v_star)[mask]
    ok = n > 0
    if ok.sum() >= 3 and np.ptp(np.log(vs[ok])) > 0:
        slope, intercept = np.polyfit(np.log(vs[ok]), np.log(n[ok]), 1)
        if 0.05 < slope < 3:
            values["beta"] = float(slope)
            values["k"] = float(np.exp(intercept))
    u = to_unconstrained(values)
    if float(np.asarray(data.ring_mask).sum()) > 0:
        u = np.asarray(_ring_start(jnp.asarray(u), data))
    return u


# The grid of the ring start (_initial_guess): log ring_scale, log(ring_growth - 1), and the
# ring_scatter it is scored at (wide enough that the grid's steps do not miss a maximum).
_RING_GRID_SCALE = np.linspace(-2.5, 2.5, 101)
_RING_GRID_GROWTH = np.linspace(math.log(0.1), math.log(4.0), 38)
_RING_GRID_SCATTER = 0.1


@jax.jit
def _ring_start(u, data):
    """``u`` with ring_scale and ring_growth at the best point of the grid of the ring term
    plus their prior (ring_scatter at _RING_GRID_SCATTER)."""
    i_s, i_g, i_sd = _INDEX["ring_scale"], _INDEX["ring_growth"], _INDEX["ring_scatter"]
    ls, lg = jnp.meshgrid(jnp.asarray(_RING_GRID_SCALE), jnp.asarray(_RING_GRID_GROWTH))
    ls, lg = ls.ravel(), lg.ravel()

    def score(a, b):
        v = u.at[i_s].set(a).at[i_g].set(b).at[i_sd].set(math.log(_RING_GRID_SCATTER))
        th = {"ring_scale": jnp.exp(a), "ring_growth": 1.0 + jnp.exp(b),
              "ring_scatter": jnp.asarray(_RING_GRID_SCATTER)}
        return jnp.sum(_ring_log_lik(th, data)) + log_prior(v)

    best = jnp.argmax(jax.vmap(score)(ls, lg))
    return u.at[i_s].set(ls[best]).at[i_g].set(lg[best])


def fit_map(data: ObservationData, *, rtol: float = 1e-8, atol: float = 1e-8,
            max_steps: int = 1000) -> MapResult:
    """The maximum a posteriori parameters for ``data`` (BFGS from optimistix)."""
    u0 = jnp.asarray(_initial_guess(data))
    u, ok, steps, lp, hinv = _solve(u0, data, rtol, atol, max_steps)
    u = np.asarray(u)
    lp = float(lp)
    if not math.isfinite(lp):
        raise GlassfracError(
            "the fit found no parameters that explain the data (log posterior is not finite); "
            "check the manifest for impossible counts or speeds"
        )
    try:
        cov = _target_covariance(u, np.asarray(hinv))
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        cov = np.diag(np.clip(np.abs(np.diag(np.asarray(hinv))), 1e-8, 1.0))
    values = {k: float(v) for k, v in natural_values(u).items()}
    return MapResult(u=u, values=values, log_posterior=lp, covariance=cov, steps=int(steps),
                     converged=bool(ok))


def check_sampler(walkers: int, steps: int, burn: int | None) -> int:
    """Refuse sampler settings emcee cannot run (the CLI checks them before the MAP fit);
    returns the burn-in [steps], a quarter of ``steps`` by default. (How many walkers the
    data need, twice the informed parameters, is checked when they are known.)"""
    if walkers < 2 or walkers % 2:
        raise GlassfracError(f"--walkers must be even and >= 2 (emcee splits them in two "
                             f"halves), got {walkers}")
    if steps < 10:
        raise GlassfracError(f"--steps must be at least 10, got {steps}")
    burn = steps // 4 if burn is None else int(burn)
    if not 0 <= burn < steps:
        raise GlassfracError(f"burn-in must be in [0, steps), got {burn} for {steps} steps")
    return burn


def sample_posterior(data: ObservationData, start: MapResult, *, seed: int, walkers: int = 32,
                     steps: int = 2000, burn: int | None = None, thin: int | None = None,
                     progress: bool = False) -> Posterior:
    """Sample the posterior with emcee, walkers around the MAP ``start``.

    Args:
        data: the observations.
        start: the MAP (its Laplace covariance shapes the initial ball).
        seed: seeds the initial ball and emcee's moves (never numpy's global state).
        walkers: number of walkers (even; at least twice the number of informed parameters).
        steps: steps per walker.
        burn: steps discarded first (default: a quarter of ``steps``).
        thin: keep every ``thin``-th step (default: about half the autocorrelation time).
        progress: show emcee's progress bar on stderr.
    """
    import emcee

    ndim = len(PARAMETERS)
    burn = check_sampler(walkers, steps, burn)
    rng = np.random.default_rng(seed)
    informed = data.informs()
    active = np.array([i for i, n in enumerate(PARAMETER_NAMES) if informed[n]], dtype=int)
    if active.size == 0:
        raise GlassfracError("no observation informs any parameter (no counts, profiles or rings)")
    nact = active.size
    if walkers < 2 * nact:
        raise GlassfracError(f"--walkers must be at least {2 * nact} (twice the {nact} fitted "
                             f"parameters), got {walkers}")
    # Only the parameters the data inform are sampled: the likelihood does not depend on the
    # others, so their posterior is their prior, drawn exactly below (fewer dimensions also
    # mix faster).
    cov = start.covariance[np.ix_(active, active)]
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        chol = np.diag(np.sqrt(np.clip(np.abs(np.diag(cov)), 1e-8, None)))
    p0 = start.u[active][None, :] + 0.1 * rng.standard_normal((walkers, nact)) @ chol.T
    u_fixed = jnp.asarray(start.u)
    idx = jnp.asarray(active)

    half = walkers // 2

    def log_prob(u):
        # emcee asks for all walkers once (the start) and for half of them at every move:
        # evaluating in halves keeps one compiled shape.
        u = np.asarray(u)
        return np.concatenate([
            np.asarray(log_posterior_active_batch(jnp.asarray(u[i:i + half]), data, u_fixed, idx))
            for i in range(0, len(u), half)
        ])

    sampler = emcee.EnsembleSampler(walkers, nact, log_prob, vectorize=True)
    # emcee draws its moves from a numpy RandomState; seed it from ours, never the global one.
    state = emcee.State(p0, random_state=np.random.RandomState(rng.integers(2**31)).get_state())
    sampler.run_mcmc(state, steps, progress=progress)

    notes: list[str] = []
    tau_act = sampler.get_autocorr_time(discard=burn, tol=0)
    kept = steps - burn
    if not np.all(np.isfinite(tau_act)) or kept < 50 * np.nanmax(tau_act):
        msg = (f"the chain ({kept} steps after burn-in) is shorter than 50 autocorrelation times "
               f"(max {np.nanmax(tau_act):.1f} steps): the intervals and ESS are rough; run more --steps")
        notes.append(msg)
        warnings.warn(msg, ChainTooShortWarning, stacklevel=2)
    if thin is None:
        thin = max(1, int(np.nanmin(tau_act) / 2)) if np.all(np.isfinite(tau_act)) else 1
    chain_act = sampler.get_chain(discard=burn, thin=thin, flat=True)
    lp = sampler.get_log_prob(discard=burn, thin=thin, flat=True)
    size = chain_act.shape[0]
    chain = np.empty((size, ndim))
    for j, p in enumerate(PARAMETERS):
        chain[:, j] = p.loc + p.scale * rng.standard_normal(size)  # prior draws (uninformed)
    chain[:, active] = chain_act
    natural = natural_values(chain)
    tau = np.zeros(ndim)
    tau[:] = 1.0  # iid prior draws: autocorrelation time 1 step of the thinned chain
    tau[active] = tau_act
    ess = {n: float(walkers * kept / tau[i]) if i in active else float(size)
           for i, n in enumerate(PARAMETER_NAMES)}
    acc = float(np.mean(sampler.acceptance_fraction))
    if acc < 0.1:
        msg = f"low acceptance fraction {acc:.2f}: the walkers barely move"
        notes.append(msg)
        warnings.warn(msg, ChainTooShortWarning, stacklevel=2)
    return Posterior(
        samples=natural,
        u_samples=np.asarray(chain),
        log_prob=np.asarray(lp),
        acceptance_fraction=acc,
        autocorr_time={n: float(tau[i]) if i in active else None
                       for i, n in enumerate(PARAMETER_NAMES)},
        ess=ess,
        walkers=walkers,
        steps=steps,
        burn=burn,
        thin=thin,
        warnings=notes,
    )
