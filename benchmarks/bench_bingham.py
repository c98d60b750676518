"""Benchmark of the Bingham normaliser and sampler against pyrecest.

Measures, in one run,

* time per evaluation and absolute error of ``log c`` for d = 3, 4, 6 at low, moderate,
  high and very high concentration: ours (``contour`` and the three Kume-Wood
  saddle-point orders) and the peer ``pyrecest`` (numpy backend, its
  ``BinghamDistribution`` normaliser), against independent references (mpmath 1-D
  integrals for d = 3 and 4, a float64 nested 1-D quadrature for d = 6);
* sampling throughput (distinct samples per second) and second-moment error for d = 3
  and 4 at concentration 10, 1e3 and 1e6: ours (rejection and MH) and the peer's sampler.

The peer runs in a separate worker process (``--peer-worker``) so that a normaliser that
does not finish can be killed after ``--peer-timeout`` seconds and so that importing it
cannot change the state of the process that times our code.

Usage (``benchmarks/run.sh`` sets up the venv and calls this)::

    python benchmarks/bench_bingham.py                 # full run, JSON + README table
    python benchmarks/bench_bingham.py --quick         # smoke test, fewer repetitions
    python benchmarks/bench_bingham.py --table FILE    # print the markdown of a JSON
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_bingham.json"
DEFAULT_README = HERE / "README.md"
BEGIN, END = "<!-- bench_bingham:begin -->", "<!-- bench_bingham:end -->"

# Concentration patterns: eigenvalues lam = -kappa * pattern (ascending, largest 0).
PATTERNS = {
    3: (1.0, 0.5, 0.0),
    4: (1.0, 0.6, 0.3, 0.0),
    5: (1.0, 0.75, 0.5, 0.25, 0.0),
    6: (1.0, 0.8, 0.6, 0.4, 0.2, 0.0),
}
NORM_LEVELS = (("low", 1.0), ("moderate", 1e2), ("high", 1e4), ("very high", 1e6))
NORM_DIMS = (3, 4, 6)
SAMPLE_DIMS = (3, 4)
SAMPLE_KAPPAS = (10.0, 1e3, 1e6)
OUR_METHODS = ("contour", "saddlepoint1", "saddlepoint2", "saddlepoint3")


def lam_of(d: int, kappa: float) -> np.ndarray:
    return -kappa * np.asarray(PATTERNS[d], dtype=float)


# =============================================================================== peer
def peer_worker() -> None:
    """Serve peer tasks: one JSON object per line on stdin, one result per line out."""
    import warnings

    warnings.simplefilter("ignore")
    os.environ.setdefault("PYRECEST_BACKEND", "numpy")
    t0 = time.perf_counter()
    import pyrecest
    import pyrecest.backend as pb
    from pyrecest.distributions import BinghamDistribution
    from pyrecest.distributions.hypersphere_subset import bingham_distribution as bd

    def out(obj):
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    out(
        {
            "ready": True,
            "import_s": time.perf_counter() - t0,
            "backend": pb.__backend_name__,
            "version": getattr(pyrecest, "__version__", "?"),
        }
    )

    def normalizer_fn(Z, public=False):
        d = len(Z)
        M = pb.eye(d)
        Za = pb.array(np.asarray(Z, dtype=float))
        if d <= 4 and not public:
            # The core: calculate_F is memoised (functools.lru_cache on Z), so call the
            # uncached function and every repetition really computes (F and dF together).
            fn = bd._calculate_F_and_dF_cached.__wrapped__
            key = tuple(float(z) for z in Z)
            return lambda: fn(key)[0]
        if d <= 4:  # the public path a user takes for a new Z: constructor + .F
            clear = bd._calculate_F_and_dF_cached.cache_clear
            return lambda: (clear(), BinghamDistribution(Za, M).F)[1]
        return lambda: BinghamDistribution(Za, M).F  # integrate_numerically for d > 4

    def timed(fn, reps, budget):
        times, val = [], None
        while True:
            t = time.perf_counter()
            val = float(fn())
            times.append(time.perf_counter() - t)
            if len(times) >= reps or sum(times) > budget:
                return val, times

    for line in sys.stdin:
        task = json.loads(line)
        try:
            if task["kind"] == "normalizer":
                val, times = timed(normalizer_fn(task["Z"]), task["reps"], task["budget_s"])
                finite = math.isfinite(val) and val > 0
                res = {
                    "status": "ok" if finite else "non-finite",
                    "F": val if math.isfinite(val) else repr(val),
                    "log_c": math.log(val) if finite else None,
                    "times_s": times,
                }
                if len(task["Z"]) <= 4:
                    _, res["public_times_s"] = timed(
                        normalizer_fn(task["Z"], public=True), task["reps"], task["budget_s"]
                    )
                out(res)
            elif task["kind"] == "scan":
                # First non-finite kappa on a log grid, then bisection to 1e-4 relative.
                def finite_at(kappa, pattern=task["pattern"]):
                    val = float(normalizer_fn([-kappa * p for p in pattern])())
                    return math.isfinite(val) and val > 0

                last_ok, first = None, None
                for kappa in task["kappas"]:
                    if not finite_at(kappa):
                        first = kappa
                        break
                    last_ok = kappa
                if first is not None and last_ok is not None:
                    while first / last_ok > 1 + 1e-4:
                        mid = math.sqrt(first * last_ok)
                        if finite_at(mid):
                            last_ok = mid
                        else:
                            first = mid
                out({"status": "ok", "first_nonfinite_kappa": first, "last_finite_kappa": last_ok})
            elif task["kind"] == "sample":
                B = BinghamDistribution(
                    pb.array(np.asarray(task["Z"])), pb.array(np.asarray(task["M"]))
                )
                _ = B.F  # normaliser once, outside the timed region
                pb.random.seed(task["seed"])
                times, xs = [], []
                for _rep in range(task["reps"]):
                    t = time.perf_counter()
                    x = np.asarray(B.sample(task["n"]), dtype=float)
                    times.append(time.perf_counter() - t)
                    xs.append(x)
                with open(task["path"], "wb") as fh:  # a name np.save does not extend
                    np.save(fh, np.stack(xs))
                out({"status": "ok", "times_s": times, "F": float(B.F)})
            else:
                out({"status": "error", "error": f"unknown task {task['kind']!r}"})
        except Exception as exc:  # report, keep serving
            out({"status": "error", "error": repr(exc)})


class Peer:
    """Client of the peer worker process with a per-task wall-clock cap."""

    def __init__(self, python: str, stderr_path: Path):
        self.python = python
        self.stderr_path = stderr_path
        self.proc = None
        self.info = None

    def _start(self):
        env = dict(os.environ, PYRECEST_BACKEND="numpy")
        self._err = open(self.stderr_path, "a")  # noqa: SIM115 (closed in _stop)
        self.proc = subprocess.Popen(
            [self.python, str(Path(__file__).resolve()), "--peer-worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._err,
            text=True,
            env=env,
        )
        self.q: queue.Queue = queue.Queue()
        threading.Thread(target=self._reader, args=(self.proc, self.q), daemon=True).start()
        self.info = self.q.get(timeout=300)
        if self.info is None:
            raise RuntimeError(f"peer worker failed to start; see {self.stderr_path}")

    @staticmethod
    def _reader(proc, q):
        for line in proc.stdout:
            q.put(json.loads(line))
        q.put(None)

    def _stop(self):
        if self.proc is not None:
            self.proc.kill()  # only the worker this client started
            self.proc.wait()
            self._err.close()
        self.proc = None

    def run(self, task: dict, timeout: float) -> dict:
        if self.proc is None:
            self._start()
        self.proc.stdin.write(json.dumps(task) + "\n")
        self.proc.stdin.flush()
        try:
            res = self.q.get(timeout=timeout)
        except queue.Empty:
            self._stop()
            return {"status": "timeout", "timeout_s": timeout}
        if res is None:
            self._stop()
            return {"status": "error", "error": "peer worker died"}
        return res

    def close(self):
        if self.proc is not None:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
            self._err.close()
            self.proc = None


# ========================================================================= references
def ref_d3_mpmath(lam, k: int | None = None, dps: int = 30):
    """``log c`` (k None) or ``E[x_k^2]`` for d = 3 from a 1-D mpmath integral.

    With axis ``k`` singled out, ``t = x_k``, ``s = 1 - t^2`` and ``(a, b)`` the other two
    eigenvalues, ``c = 2 pi int_0^1 exp(l_k (1-s) + (a+b) s/2) I0((a-b) s/2) (1-s)^(-1/2) ds``
    (the azimuth integrated out); ``E[x_k^2]`` has ``(1-s)^(+1/2)`` instead.
    """
    import mpmath as mp

    with mp.workdps(dps):
        lam = [mp.mpf(float(v)) for v in lam]
        kk = 2 if k is None else k
        lk = lam[kk]
        a, b = [lam[i] for i in range(3) if i != kk]
        top = max(lam)

        def base(s):
            return mp.exp(lk * (1 - s) + (a + b) * s / 2 - top) * mp.besseli(0, (a - b) * s / 2)

        # s in [0, 1/2] directly; s in [1/2, 1] through r = sqrt(1 - s) (no singularity).
        spread = max(abs(v) for v in lam)
        pts_s = [p for p in _grade_points(spread) if p <= mp.mpf("0.5")]
        pts_r = [p for p in _grade_points(math.sqrt(float(spread))) if p <= mp.sqrt(0.5)]
        pts_r[-1] = mp.sqrt(mp.mpf("0.5"))

        def integral(power):  # int_0^1 base(s) (1-s)^power ds, power = -1/2 or +1/2
            a1, e1 = mp.quad(lambda s: base(s) * (1 - s) ** power, pts_s, error=True)
            a2, e2 = mp.quad(
                lambda r: 2 * base(1 - r * r) * r ** (2 * power + 1), pts_r, error=True
            )
            return a1 + a2, e1 + e2

        c, ec = integral(mp.mpf(-0.5))
        if k is None:
            return float(top + mp.log(2 * mp.pi * c)), float(ec / c)
        m, em = integral(mp.mpf(0.5))
        return float(m / c), float(em / m + ec / c)


def _grade_points(spread):
    """Breakpoints on [0, 1] graded geometrically towards both ends (mpmath numbers)."""
    import mpmath as mp

    kmax = max(2, int(math.ceil(math.log10(float(spread) + 1.0))) + 3)
    lo = [mp.mpf(10) ** (-j) for j in range(kmax, 0, -1)]
    hi = [1 - mp.mpf(10) ** (-j) for j in range(1, kmax + 1)]
    return [mp.mpf(0)] + lo + [mp.mpf("0.5")] + hi + [mp.mpf(1)]


def ref_d4_mpmath(lam, k: int | None = None, dps: int = 30):
    """``log c`` (k None) or ``E[x_k^2]`` for d = 4 from the Hopf-coordinate integral.

    ``c = 2 pi^2 int_0^1 g12(u) g34(1-u) du``, ``g_ab(u) = exp((la+lb)u/2) I0((la-lb)u/2)``;
    ``d g_ab(u) / d la = (u/2) exp((la+lb)u/2) (I0(z) + I1(z))``, ``z = (la-lb)u/2``.
    """
    import mpmath as mp

    with mp.workdps(dps):
        l1, l2, l3, l4 = (mp.mpf(float(v)) for v in lam)
        top = max(l1, l2, l3, l4)

        def g(la, lb, u, deriv):
            z = (la - lb) * u / 2
            e = mp.exp((la + lb) * u / 2 - top / 2)
            if deriv == 0:
                return e * mp.besseli(0, z)
            sign = 1 if deriv == 1 else -1  # derivative w.r.t. la (1) or lb (2)
            return (u / 2) * e * (mp.besseli(0, z) + sign * mp.besseli(1, z))

        pts = _grade_points(max(abs(v) for v in (l1, l2, l3, l4)))
        c, ec = mp.quad(lambda u: g(l1, l2, u, 0) * g(l3, l4, 1 - u, 0), pts, error=True)
        if k is None:
            return float(top + mp.log(2 * mp.pi**2 * c)), float(ec / c)
        d12 = {0: 1, 1: 2}.get(k, 0)
        d34 = {2: 1, 3: 2}.get(k, 0)
        m, em = mp.quad(lambda u: g(l1, l2, u, d12) * g(l3, l4, 1 - u, d34), pts, error=True)
        return float(m / c), float(abs(em / m) + ec / c)


def _graded_gauss(n_per_panel: int = 16, levels: int = 45):
    """Composite Gauss-Legendre rule on [0, 1], panels halving towards both ends.

    Returns nodes ``u``, complements ``w = 1 - u`` (accurate near 1) and weights.
    """
    x, wt = np.polynomial.legendre.leggauss(n_per_panel)
    edges = np.concatenate([[0.0], 2.0 ** -np.arange(levels, 0, -1)])  # 0 .. 1/2
    us, ws = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        us.append(0.5 * (b - a) * x + 0.5 * (a + b))
        ws.append(0.5 * (b - a) * wt)
    u_lo, w_lo = np.concatenate(us), np.concatenate(ws)
    u = np.concatenate([u_lo, 1.0 - u_lo[::-1]])
    comp = np.concatenate([1.0 - u_lo, u_lo[::-1]])
    return u, comp, np.concatenate([w_lo, w_lo[::-1]])


_GG = None


def _c2(m1, m2):
    """``c`` for d = 2 (surface measure), scaled Bessel so it never overflows."""
    from scipy.special import ive

    return 2 * np.pi * np.exp(np.maximum(m1, m2)) * ive(0, 0.5 * np.abs(m1 - m2))


def _c4_nested(mu):
    """``c`` for d = 4, ``mu`` of shape (..., 4): Gauss rule on the Hopf integral."""
    u, w, wt = _GG
    mu = np.asarray(mu, dtype=float)[..., None, :]
    g12 = _c2(u * mu[..., 0], u * mu[..., 1])
    g34 = _c2(w * mu[..., 2], w * mu[..., 3])
    return 0.5 * (g12 * g34 * wt).sum(axis=-1)


def ref_d6_nested(lam):
    """``log c`` for d = 6 by a float64 nested 1-D recursion (independent of our code).

    Splitting ``x = (sqrt(u) y, sqrt(1-u) z)``, ``y in S^1``, ``z in S^3``, gives
    ``c_6(lam) = 1/2 int_0^1 (1-u) c_2(u lam_12) c_4((1-u) lam_3456) du`` and, the same
    way, ``c_4(mu) = 1/2 int_0^1 c_2(v mu_12) c_2((1-v) mu_34) dv``; both integrals use a
    composite Gauss-Legendre rule graded towards the ends (16 nodes on each of 92
    panels), ``c_2`` the scaled Bessel closed form.
    """
    global _GG
    if _GG is None:
        _GG = _graded_gauss()
    lam = np.sort(np.asarray(lam, dtype=float))
    top = lam[-1]
    lam = lam - top
    u, w, wt = _GG
    inner = _c4_nested(w[:, None] * lam[2:])  # (K,)
    outer = 0.5 * w * _c2(u * lam[0], u * lam[1]) * inner
    return float(top + np.log((outer * wt).sum()))


def ref_d4_nested(lam):
    """Same Gauss machinery for d = 4 (used to validate it against mpmath)."""
    global _GG
    if _GG is None:
        _GG = _graded_gauss()
    lam = np.sort(np.asarray(lam, dtype=float))
    return float(lam[-1] + np.log(_c4_nested(lam - lam[-1])))


# ============================================================================= timing
def time_call(fn, *, min_time: float = 0.02, repeat: int = 7) -> dict:
    """Median time per call: ``repeat`` loops, each of enough calls to last ``min_time``."""
    fn()
    loops = 1
    while True:
        t = time.perf_counter()
        for _ in range(loops):
            fn()
        dt = time.perf_counter() - t
        if dt >= min_time or loops >= 1 << 20:
            break
        loops *= max(2, int(min_time / max(dt, 1e-9)))
    per = [dt / loops]
    for _ in range(repeat - 1):
        t = time.perf_counter()
        for _ in range(loops):
            fn()
        per.append((time.perf_counter() - t) / loops)
    return {
        "median_s": float(np.median(per)),
        "min_s": float(min(per)),
        "repeat": repeat,
        "loops": loops,
    }


def count_distinct(x: np.ndarray) -> int:
    x = np.ascontiguousarray(x, dtype=np.float64)
    rows = x.view(np.dtype((np.void, x.dtype.itemsize * x.shape[1]))).ravel()
    return int(np.unique(rows).size)


# ========================================================================= benchmarks
def bench_normalizer(peer: Peer | None, args, log) -> dict:
    from bingham_bayes import Bingham
    from bingham_bayes.special import normalizer as nz

    cases = []
    for d in NORM_DIMS:
        for level, kappa in NORM_LEVELS:
            lam = lam_of(d, kappa)
            t = time.perf_counter()
            if d == 3:
                ref, ref_err = ref_d3_mpmath(lam)
                ref_kind = "mpmath 1-D integral (dps 30)"
            elif d == 4:
                ref, ref_err = ref_d4_mpmath(lam)
                ref_kind = "mpmath Hopf 1-D integral (dps 30)"
            else:
                ref, ref_err = ref_d6_nested(lam), None
                ref_kind = "float64 nested 1-D Gauss recursion"
            ref_time = time.perf_counter() - t
            case = {
                "d": d,
                "level": level,
                "kappa": kappa,
                "lam": lam.tolist(),
                "ref": ref,
                "ref_kind": ref_kind,
                "ref_quad_err_est": ref_err,
                "ref_time_s": ref_time,
                "ours": {},
            }
            for m in OUR_METHODS:
                val = float(nz.log_normalizer(lam, method=m))
                tm = time_call(
                    lambda m=m, lam=lam: nz.log_normalizer(lam, method=m), repeat=args.repeat
                )
                case["ours"][m] = {
                    "log_c": val,
                    "abs_err": abs(val - ref),
                    "time_s": tm["median_s"],
                    "timing": tm,
                }
            tm = time_call(
                lambda lam=lam: (nz.log_normalizer(lam), nz.grad_log_normalizer(lam)),
                repeat=args.repeat,
            )
            case["ours"]["contour+grad"] = {"time_s": tm["median_s"], "timing": tm}
            A = np.diag(lam)
            tm = time_call(lambda A=A: Bingham(A).log_normalizer(), repeat=args.repeat)
            case["ours"]["public"] = {
                "time_s": tm["median_s"],
                "timing": tm,
                "call": "Bingham(np.diag(lam)).log_normalizer()",
            }
            batch = np.tile(lam, (args.batch, 1))
            tm = time_call(lambda batch=batch: nz.log_normalizer(batch), repeat=args.repeat)
            case["ours"]["contour_batched"] = {
                "time_s": tm["median_s"] / args.batch,
                "batch": args.batch,
                "timing": tm,
            }
            if d == 6:
                case["ours"]["contour"]["diff_vs_nested_ref"] = case["ours"]["contour"]["abs_err"]
            # peer
            if peer is None:
                case["peer"] = {"status": "skipped"}
            else:
                res = peer.run(
                    {
                        "kind": "normalizer",
                        "Z": lam.tolist(),
                        "reps": args.peer_reps,
                        "budget_s": args.peer_budget,
                    },
                    timeout=args.peer_timeout + args.peer_budget + 2,
                )
                if res["status"] in ("ok", "non-finite"):
                    if res["times_s"][0] > args.peer_timeout:
                        res["status"] = "timeout"
                    res["time_s"] = float(np.median(res["times_s"]))
                    if "public_times_s" in res:
                        res["public_time_s"] = float(np.median(res["public_times_s"]))
                if res.get("log_c") is not None:
                    res["abs_err"] = abs(res["log_c"] - ref)
                case["peer"] = res
            cases.append(case)
            p = case["peer"]
            oc = case["ours"]["contour"]
            log(
                f"  normaliser d={d} {level:9s} ref={ref:.15g} ours err={oc['abs_err']:.1e}"
                f" t={oc['time_s'] * 1e6:.1f}us | peer {p['status']}"
                + (f" t={p['time_s'] * 1e3:.2f}ms" if "time_s" in p else "")
                + (f" err={p['abs_err']:.1e}" if "abs_err" in p else "")
            )
    return {"cases": cases}


def bench_peer_extra(peer: Peer | None, args, log) -> dict:
    """Where the peer's normaliser breaks down (d = 3, 4) and whether it finishes for d = 5."""
    if peer is None:
        return {}
    out = {}
    kappas = [float(k) for k in np.round(np.geomspace(100, 1e5, 61), 6)]
    for d in (3, 4):
        res = peer.run(
            {"kind": "scan", "pattern": list(PATTERNS[d]), "kappas": kappas}, timeout=120
        )
        k = res.get("first_nonfinite_kappa")
        lam = lam_of(d, k) if k else None
        out[f"d{d}_first_nonfinite"] = {
            "pattern": list(PATTERNS[d]),
            "kappa": k,
            "lam": None if k is None else lam.tolist(),
            # the peer's Bessel arguments: pair (Z1, Z2) for d = 3, pairs (Z1, Z2), (Z3, Z4)
            # for d = 4
            "max_pair_difference": None
            if k is None
            else float(
                k
                * max(
                    abs(PATTERNS[d][0] - PATTERNS[d][1]),
                    abs(PATTERNS[d][2] - PATTERNS[d][3]) if d == 4 else 0.0,
                )
            ),
            "last_finite_kappa": res.get("last_finite_kappa"),
            "grid": "61 log-spaced kappas in [1e2, 1e5], then bisection to 1e-4",
            "status": res["status"],
        }
        log(f"  peer d={d}: first non-finite log c at kappa={k}")
    # The failure follows the difference within the peer's Bessel pair, not the overall
    # concentration: a large but nearly equal pair still works.
    lam = np.array([-1e4, -1e4 + 1.0, 0.0])
    res = peer.run(
        {"kind": "normalizer", "Z": lam.tolist(), "reps": 1, "budget_s": 0},
        timeout=args.peer_timeout + 2,
    )
    if res.get("log_c") is not None:
        res["abs_err"] = abs(res["log_c"] - ref_d3_mpmath(lam)[0])
    out["d3_large_close_pair"] = {"lam": lam.tolist(), **res}
    log(f"  peer d=3 lam={lam.tolist()}: {res['status']} err={res.get('abs_err')}")
    lam5 = lam_of(5, 1.0)
    res = peer.run(
        {"kind": "normalizer", "Z": lam5.tolist(), "reps": 1, "budget_s": 0},
        timeout=args.peer_timeout + 2,
    )
    if res["status"] == "ok":
        from bingham_bayes.special import normalizer as nz

        res["abs_err_vs_our_contour"] = abs(res["log_c"] - float(nz.log_normalizer(lam5)))
    out["d5_low"] = {"lam": lam5.tolist(), **res}
    log(f"  peer d=5 low: {res['status']}")
    return out


def _moment_errors(x, b, S, hess_diag):
    """Errors of the sample second moment of ``x`` (n, d) against the exact ``S``."""
    n = x.shape[0]
    Sh = x.T @ x / n
    ax = b.axes
    m = np.einsum("ij,jk,ki->i", ax.T, S, ax)  # exact principal moments
    mh = np.einsum("ij,jk,ki->i", ax.T, Sh, ax)
    se = np.sqrt(np.maximum(hess_diag, 0.0) / n)
    return {
        "n": n,
        "max_abs_err": float(np.max(np.abs(Sh - S))),
        "max_rel_err_principal": float(np.max(np.abs(mh - m) / m)),
        "max_err_in_iid_se": float(np.max(np.abs(mh - m) / se)),
    }


def _moment_reference(lam):
    d = len(lam)
    f = ref_d3_mpmath if d == 3 else ref_d4_mpmath
    return np.array([f(lam, k=i, dps=20)[0] for i in range(d)])


def bench_sampling(peer: Peer | None, args, log) -> dict:
    from bingham_bayes import Bingham
    from bingham_bayes.special import normalizer as nz

    cases = []
    for d in SAMPLE_DIMS:
        rot = np.linalg.qr(np.random.default_rng(1000 + d).standard_normal((d, d)))[0]
        for kappa in SAMPLE_KAPPAS:
            Z = lam_of(d, kappa)
            A = (rot * Z) @ rot.T
            b = Bingham(A)
            S = b.second_moment()
            hess_diag = np.diag(nz.hess_log_normalizer(b.concentrations))
            m_ours = b.grad_log_normalizer()
            m_ref = _moment_reference(b.concentrations)
            case = {
                "d": d,
                "kappa": kappa,
                "Z": Z.tolist(),
                "second_moment_check": {
                    "ours": m_ours.tolist(),
                    "mpmath": m_ref.tolist(),
                    "max_rel_diff": float(np.max(np.abs(m_ours - m_ref) / m_ref)),
                },
                "acceptance_rate": b.acceptance_rate,
            }
            for method, n, reps in (
                ("rejection", args.n_rej, args.reps_rej),
                ("mh", args.n_mh, args.reps_mh),
            ):
                times, x0 = [], None
                for r in range(reps):
                    t = time.perf_counter()
                    x = b.sample((n,), rng=r, method=method)
                    times.append(time.perf_counter() - t)
                    if x0 is None:
                        x0 = x
                tmed = float(np.median(times))
                distinct = count_distinct(x0)
                case[method] = {
                    "n": n,
                    "reps": reps,
                    "time_s": tmed,
                    "times_s": times,
                    "samples_per_s": n / tmed,
                    "distinct": distinct,
                    "distinct_frac": distinct / n,
                    "distinct_per_s": distinct / tmed,
                    "moments": _moment_errors(x0, b, S, hess_diag),
                    "moments_at_peer_n": _moment_errors(x0[: args.n_peer], b, S, hess_diag),
                }
            if peer is None:
                case["peer"] = {"status": "skipped"}
            else:
                path = HERE / "results" / f"peer_samples_d{d}_k{kappa:g}.npy.tmp"
                res = peer.run(
                    {
                        "kind": "sample",
                        "Z": Z.tolist(),
                        "M": rot.tolist(),
                        "n": args.n_peer,
                        "reps": args.reps_peer,
                        "seed": 7,
                        "path": str(path),
                    },
                    timeout=600,
                )
                if res["status"] == "ok":
                    xs = np.load(path)
                    path.unlink()
                    ts = np.asarray(res["times_s"])
                    dist = np.array([count_distinct(x) for x in xs])
                    res.update(
                        {
                            "n": args.n_peer,
                            "reps": args.reps_peer,
                            "time_s": float(np.median(ts)),
                            "samples_per_s": float(np.median(args.n_peer / ts)),
                            "distinct": dist.tolist(),
                            "distinct_frac": float(np.median(dist) / args.n_peer),
                            "distinct_per_s": float(np.median(dist / ts)),
                            "moments": _moment_errors(xs[0], b, S, hess_diag),
                        }
                    )
                    res["F_finite"] = bool(math.isfinite(res["F"]))
                case["peer"] = res
            p = case["peer"]
            log(
                f"  sampling d={d} kappa={kappa:g}: rej {case['rejection']['distinct_per_s']:.3g}/s"
                f" relerr {case['rejection']['moments']['max_rel_err_principal']:.2g}"
                f" | mh {case['mh']['distinct_per_s']:.3g}/s"
                f" | peer {p.get('distinct_per_s', float('nan')):.3g}/s"
                f" distinct {p.get('distinct_frac', float('nan')):.3f}"
                f" relerr {p.get('moments', {}).get('max_rel_err_principal', float('nan')):.2g}"
            )
            cases.append(case)
    return {"cases": cases}


def reference_checks(log) -> dict:
    """Validate the float64 nested Gauss recursion against mpmath (d = 4) and c(0)."""
    from bingham_bayes.special import normalizer as nz

    out = {"d4_nested_vs_mpmath": [], "zero_concentration": {}}
    for _level, kappa in NORM_LEVELS:
        lam = lam_of(4, kappa)
        out["d4_nested_vs_mpmath"].append(
            {"kappa": kappa, "abs_diff": abs(ref_d4_nested(lam) - ref_d4_mpmath(lam)[0])}
        )
    for d, ref in (
        (3, ref_d3_mpmath(np.zeros(3))[0]),
        (4, ref_d4_mpmath(np.zeros(4))[0]),
        (6, ref_d6_nested(np.zeros(6))),
    ):
        out["zero_concentration"][str(d)] = {
            "ref": ref,
            "log_area": nz.log_sphere_area(d),
            "abs_diff": abs(ref - nz.log_sphere_area(d)),
        }
    worst = max(c["abs_diff"] for c in out["d4_nested_vs_mpmath"])
    log(f"  nested Gauss recursion vs mpmath (d=4): max |diff| {worst:.1e}")
    return out


# ============================================================================ summary
def summarize(res: dict) -> dict:
    s = {"normalizer": [], "sampling": []}
    for c in res["normalizer"]["cases"]:
        p = c["peer"]
        row = {
            "d": c["d"],
            "level": c["level"],
            "kappa": c["kappa"],
            "ours_contour_time_s": c["ours"]["contour"]["time_s"],
            "ours_contour_abs_err": c["ours"]["contour"]["abs_err"],
            "peer_status": p["status"],
        }
        if p["status"] == "ok":
            row["time_ratio_ours_over_peer"] = c["ours"]["contour"]["time_s"] / p["time_s"]
            row["time_ratio_ours_with_grad_over_peer"] = (
                c["ours"]["contour+grad"]["time_s"] / p["time_s"]
            )
            row["time_ratio_ours_over_peer_min_times"] = c["ours"]["contour"]["timing"][
                "min_s"
            ] / min(p["times_s"])
            row["peer_abs_err"] = p["abs_err"]
        s["normalizer"].append(row)
    for c in res["sampling"]["cases"]:
        p = c["peer"]
        row = {
            "d": c["d"],
            "kappa": c["kappa"],
            "ours_rejection_distinct_per_s": c["rejection"]["distinct_per_s"],
            "ours_mh_distinct_per_s": c["mh"]["distinct_per_s"],
        }
        if "distinct_per_s" in p:
            row["throughput_ratio_rejection_over_peer"] = (
                c["rejection"]["distinct_per_s"] / p["distinct_per_s"]
            )
            row["throughput_ratio_mh_over_peer"] = c["mh"]["distinct_per_s"] / p["distinct_per_s"]
            row["peer_moment_rel_err"] = p["moments"]["max_rel_err_principal"]
        row["ours_moment_rel_err"] = c["rejection"]["moments"]["max_rel_err_principal"]
        row["ours_moment_rel_err_at_peer_n"] = c["rejection"]["moments_at_peer_n"][
            "max_rel_err_principal"
        ]
        s["sampling"].append(row)
    ok = [
        r["time_ratio_ours_over_peer"] for r in s["normalizer"] if "time_ratio_ours_over_peer" in r
    ]
    okm = [
        r["time_ratio_ours_over_peer_min_times"]
        for r in s["normalizer"]
        if "time_ratio_ours_over_peer_min_times" in r
    ]
    thr = [
        r["throughput_ratio_rejection_over_peer"]
        for r in s["sampling"]
        if "throughput_ratio_rejection_over_peer" in r
    ]
    s["headline"] = {
        "normalizer_time_ratio_where_peer_works": [min(ok), max(ok)] if ok else None,
        "normalizer_time_ratio_where_peer_works_min_times": ([min(okm), max(okm)] if okm else None),
        "peer_failures": [
            f"d={r['d']} {r['level']}: {r['peer_status']}"
            for r in s["normalizer"]
            if r["peer_status"] != "ok"
        ],
        "sampling_throughput_ratio_rejection_over_peer": [min(thr), max(thr)] if thr else None,
    }
    return s


def _fmt_t(t):
    if t is None:
        return "-"
    if t < 1e-3:
        return f"{t * 1e6:.1f} µs"
    if t < 1:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.2f} s"


def _fmt_e(e):
    if e is None:
        return "-"
    return "0" if e == 0 else f"{e:.1e}"


def _fmt_rate(r):
    return "-" if r is None else f"{r:.3g}"


def markdown(res: dict) -> str:
    meta = res["meta"]
    L = []
    L.append(
        f"Machine: {meta['nproc']} cores (`nproc`), {meta['cpu_model']}; "
        f"{meta['date_utc']}; Python {meta['python']}, numpy {meta['numpy']}, "
        f"scipy {meta['scipy']}, mpmath {meta['mpmath']}, pyrecest {meta['pyrecest']} "
        f"(backend `{meta['pyrecest_backend']}`); threads "
        f"OMP/OPENBLAS={meta['threads']}; 1-min load average {meta['loadavg_start'][0]:.1f} "
        f"at the start, {meta['loadavg_end'][0]:.1f} at the end (the machine is shared: "
        "timings are medians, minima are in the JSON). Total run "
        f"{meta['total_s']:.0f} s. "
        f"Command: `{meta['command']}`."
    )
    L.append("")
    L.append("### Normaliser: time per evaluation and |error| of log c")
    L.append("")
    L.append(
        "Eigenvalues `lam = -kappa * pattern`, pattern d=3 `(1, .5, 0)`, d=4 "
        "`(1, .6, .3, 0)`, d=6 `(1, .8, .6, .4, .2, 0)`. Ours: one call of "
        "`special.normalizer.log_normalizer(lam, method=...)` on a single vector; "
        '"+grad" adds `grad_log_normalizer` (the peer always computes F and dF '
        'together); "batched" is per vector in a batch of '
        f"{res['normalizer']['cases'][0]['ours']['contour_batched']['batch']}. "
        "Peer: `BinghamDistribution` normaliser (uncached), capped at "
        f"{meta['peer_timeout_s']:g} s."
    )
    L.append("")
    L.append(
        "| d | level | kappa | ours contour: time | +grad | batched | `Bingham(A)` | "
        "|err| | sp1 |err| | sp2 |err| | sp3 |err| | sp3 time | peer: core time | "
        "public time | peer |err| | time ours/peer | ours+grad/peer |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for c in res["normalizer"]["cases"]:
        o, p = c["ours"], c["peer"]
        pub = _fmt_t(p.get("public_time_s"))
        ratio = ratio_g = "peer fails"
        if p["status"] == "ok":
            pt, pe = _fmt_t(p["time_s"]), _fmt_e(p["abs_err"])
            ratio = f"{o['contour']['time_s'] / p['time_s']:.3f}"
            ratio_g = f"{o['contour+grad']['time_s'] / p['time_s']:.3f}"
        elif p["status"] == "non-finite":
            pt, pe = _fmt_t(p["time_s"]), f"fails: F = {p['F']}"
        elif p["status"] == "timeout":
            pt, pe = f"> {meta['peer_timeout_s']:g} s", "did not finish"
        else:
            pt, pe = "-", p["status"] + (f": {p['error']}" if "error" in p else "")
            ratio = ratio_g = "-"
        L.append(
            f"| {c['d']} | {c['level']} | {c['kappa']:g} | {_fmt_t(o['contour']['time_s'])} | "
            f"{_fmt_t(o['contour+grad']['time_s'])} | {_fmt_t(o['contour_batched']['time_s'])} | "
            f"{_fmt_t(o['public']['time_s'])} | "
            f"{_fmt_e(o['contour']['abs_err'])} | {_fmt_e(o['saddlepoint1']['abs_err'])} | "
            f"{_fmt_e(o['saddlepoint2']['abs_err'])} | {_fmt_e(o['saddlepoint3']['abs_err'])} | "
            f"{_fmt_t(o['saddlepoint3']['time_s'])} | {pt} | {pub} | {pe} | {ratio} | "
            f"{ratio_g} |"
        )
    L.append("")
    L.append(
        "References: "
        + "; ".join(sorted({f"d={c['d']}: {c['ref_kind']}" for c in res["normalizer"]["cases"]}))
        + "."
    )
    rc = res.get("reference_checks", {})
    if rc:
        worst = max(x["abs_diff"] for x in rc["d4_nested_vs_mpmath"])
        z = rc["zero_concentration"]
        L.append(
            f"The float64 nested recursion agrees with mpmath to {worst:.1e} on the d=4 "
            f"cases; at zero concentration the references match log|S^(d-1)| to "
            f"{max(v['abs_diff'] for v in z.values()):.1e}."
        )
    ex = res.get("peer_extra", {})
    if ex:
        bits = []
        for d in (3, 4):
            e = ex.get(f"d{d}_first_nonfinite")
            if e and e["kappa"]:
                bits.append(
                    f"d={d}: first non-finite at kappa = {e['kappa']:.4g} (largest "
                    f"within-pair eigenvalue difference {e['max_pair_difference']:.4g})"
                )
        e = ex.get("d3_large_close_pair")
        if e:
            bits.append(
                f"d=3, lam = {e['lam']}: {e['status']}"
                + (f" (|err| {e['abs_err']:.1e})" if "abs_err" in e else "")
            )
        e5 = ex.get("d5_low")
        if e5:
            st = e5["status"]
            bits.append(
                "d=5, kappa=1: "
                + (
                    f"did not finish in {meta['peer_timeout_s']:g} s"
                    if st == "timeout"
                    else f"{st}, {_fmt_t(e5.get('time_s'))}"
                )
            )
        L.append("Peer breakdown (log-spaced kappa scan): " + "; ".join(bits) + ".")
    L.append("")
    L.append("### Sampling: distinct samples per second and second-moment error")
    L.append("")
    sc = res["sampling"]["cases"][0]
    L.append(
        f"Ours: `Bingham(A).sample((n,), rng=r, method=...)`, n = {sc['rejection']['n']:,} "
        f"(rejection) / {sc['mh']['n']:,} (mh); peer: `BinghamDistribution.sample(n)`, "
        f"n = {sc['peer'].get('n', '-')}; A rotated by a fixed random orthogonal matrix. "
        "Distinct = distinct rows. Moment error = max over the principal axes of "
        "|sample E[(a_i'x)^2] - exact| / exact, exact = our `second_moment()` (checked "
        "against mpmath in the last column); in brackets the same error in units of "
        "the i.i.d. Monte Carlo standard error; abs err = max |sample E[xx'] - exact| over "
        'the entries; "@n_peer" = ours on the peer\'s sample size.'
    )
    L.append("")
    L.append(
        "| d | kappa | rejection: distinct/s | acc. rate | rel. moment err | abs err | "
        "rel. err @n_peer | mh: distinct/s | distinct % | rel. moment err | "
        "peer: distinct/s | distinct % | rel. moment err | abs err | "
        "distinct/s rejection/peer | exact moments vs mpmath |"
    )
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for c in res["sampling"]["cases"]:
        r, m, p = c["rejection"], c["mh"], c["peer"]
        if "distinct_per_s" in p:
            pr = (
                f"{_fmt_rate(p['distinct_per_s'])} | {100 * p['distinct_frac']:.2g} | "
                f"{p['moments']['max_rel_err_principal']:.2g} "
                f"({p['moments']['max_err_in_iid_se']:.3g} SE) | "
                f"{p['moments']['max_abs_err']:.1e}"
            )
            ratio = f"{r['distinct_per_s'] / p['distinct_per_s']:.3g}"
        else:
            pr, ratio = f"{p['status']} | - | - | -", "-"
        L.append(
            f"| {c['d']} | {c['kappa']:g} | {_fmt_rate(r['distinct_per_s'])} | "
            f"{c['acceptance_rate']:.3f} | {r['moments']['max_rel_err_principal']:.2g} "
            f"({r['moments']['max_err_in_iid_se']:.2g} SE) | "
            f"{r['moments']['max_abs_err']:.1e} | "
            f"{r['moments_at_peer_n']['max_rel_err_principal']:.2g} | "
            f"{_fmt_rate(m['distinct_per_s'])} | {100 * m['distinct_frac']:.3g} | "
            f"{m['moments']['max_rel_err_principal']:.2g} "
            f"({m['moments']['max_err_in_iid_se']:.3g} SE) | {pr} | {ratio} | "
            f"{c['second_moment_check']['max_rel_diff']:.1e} |"
        )
    h = res["summary"]["headline"]
    L.append("")
    if h["normalizer_time_ratio_where_peer_works"]:
        lo, hi = h["normalizer_time_ratio_where_peer_works"]
        L.append(
            f"Normaliser time ours/peer where the peer works: {lo:.3f} - {hi:.3f} (medians)"
            + (
                " / {:.3f} - {:.3f} (minima of the repetitions)".format(
                    *h["normalizer_time_ratio_where_peer_works_min_times"]
                )
                if h.get("normalizer_time_ratio_where_peer_works_min_times")
                else ""
            )
            + f". Peer fails: {', '.join(h['peer_failures']) or 'nowhere'}."
        )
    if h["sampling_throughput_ratio_rejection_over_peer"]:
        lo, hi = h["sampling_throughput_ratio_rejection_over_peer"]
        L.append(f"Distinct samples per second, ours (rejection) / peer: {lo:.3g} - {hi:.3g}.")
    return "\n".join(L) + "\n"


def update_readme(path: Path, md: str) -> None:
    block = (
        f"{BEGIN}\n<!-- generated by benchmarks/bench_bingham.py from "
        f"results/bench_bingham.json; do not edit by hand -->\n{md}{END}"
    )
    text = path.read_text() if path.exists() else ""
    if BEGIN in text and END in text:
        pre, rest = text.split(BEGIN, 1)
        post = rest.split(END, 1)[1]
        text = pre + block + post
    else:
        text = text + ("\n" if text else "") + block + "\n"
    path.write_text(text)


# =============================================================================== main
def machine_meta(args) -> dict:
    import mpmath
    import scipy

    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        from importlib.metadata import version

        pyrecest_version = version("pyrecest")
    except Exception:
        pyrecest_version = None
    # nproc honours OMP_NUM_THREADS (set to 1 for the timings): ask it without.
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    nproc = subprocess.run(["nproc"], capture_output=True, text=True, env=env).stdout.strip()
    return {
        "commit": _commit(),
        "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "nproc": int(nproc) if nproc.isdigit() else os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)),
        "cpu_model": cpu,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "mpmath": mpmath.__version__,
        "pyrecest": pyrecest_version,
        "threads": os.environ.get("OMP_NUM_THREADS", "unset")
        + "/"
        + os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
        "peer_timeout_s": args.peer_timeout,
        "command": args.command,
        "quick": args.quick,
        "loadavg_start": list(os.getloadavg()),
    }


def main(argv=None) -> int:
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument(
        "--readme",
        default=str(DEFAULT_README),
        help="README whose generated block is replaced ('' to skip)",
    )
    ap.add_argument("--quick", action="store_true", help="smoke test: small n, few repeats")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--peer-timeout", type=float, default=20.0)
    ap.add_argument("--peer-python", default=sys.executable)
    ap.add_argument("--table", type=Path, help="print the markdown of an existing JSON and exit")
    ap.add_argument("--peer-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--command", default="bash benchmarks/run.sh")
    args = ap.parse_args(argv)
    if args.peer_worker:
        peer_worker()
        return 0
    if args.table:
        res = json.loads(args.table.read_text())
        sys.stdout.write(markdown(res))
        return 0
    q = args.quick
    args.repeat = 3 if q else 15
    args.batch = 1000
    args.peer_reps = 3 if q else 15
    args.peer_budget = 1.0 if q else 3.0
    args.n_rej, args.reps_rej = (100_000, 2) if q else (1_000_000, 5)
    args.n_mh, args.reps_mh = (100_000, 1) if q else (1_000_000, 3)
    args.n_peer, args.reps_peer = (500, 1) if q else (3000, 3)

    t_start = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:6.1f}s] {msg}", flush=True)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    peer = None
    if not args.no_peer:
        peer = Peer(args.peer_python, args.out.parent / "peer_stderr.tmp")
    res = {"meta": machine_meta(args)}
    try:
        log("reference checks")
        res["reference_checks"] = reference_checks(log)
        log("normaliser")
        res["normalizer"] = bench_normalizer(peer, args, log)
        log("peer breakdown")
        res["peer_extra"] = bench_peer_extra(peer, args, log)
        log("sampling")
        res["sampling"] = bench_sampling(peer, args, log)
        if peer is not None and peer.info:
            res["meta"]["pyrecest_backend"] = peer.info.get("backend")
            res["meta"]["pyrecest_import_s"] = peer.info.get("import_s")
    finally:
        if peer is not None:
            peer.close()
    res["meta"].setdefault("pyrecest_backend", None)
    res["meta"]["total_s"] = time.perf_counter() - t_start
    res["meta"]["loadavg_end"] = list(os.getloadavg())
    res["summary"] = summarize(res)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    md = markdown(res)
    sys.stdout.write("\n" + md)
    if args.readme and not q:
        update_readme(Path(args.readme), md)
    log(f"wrote {args.out}")
    return 0


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


if __name__ == "__main__":
    sys.exit(main())
