"""The ``bingham-bayes`` command line."""

from __future__ import annotations

import argparse
import sys

import numpy as np

__all__ = ["main"]


def _demo(args: argparse.Namespace) -> int:
    from .distributions.bingham import Bingham

    conc = np.array(args.concentrations, dtype=float)
    dist = Bingham(np.diag(conc))
    print(f"Bingham distribution on S^{dist.dim - 1}: concentrations {dist.concentrations}")
    print(f"  log normaliser (exact, contour/Bessel): {dist.log_normalizer():.15f}")
    for order in (1, 2, 3):
        approx = dist.log_normalizer(method=f"saddlepoint{order}")
        err = approx - dist.log_normalizer()
        print(f"  saddle-point order {order}: {approx:.15f}  (error {err:+.2e})")
    x = dist.sample((args.n,), rng=args.seed)
    print(f"  {args.n} exact samples, acceptance rate {dist.acceptance_rate:.3f}")
    print("  E[x x'] exact diagonal :", np.round(np.diag(dist.second_moment()), 6))
    print("  E[x x'] sample diagonal:", np.round(np.mean(x * x, axis=0), 6))
    fit = Bingham.fit(x)
    print("  maximum-likelihood fit of the samples:", np.round(fit.concentrations, 3))
    print(f"  entropy {dist.entropy():.6f}, KL(fit || true) {fit.kl(dist):.2e}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``bingham-bayes`` command.

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    parser = argparse.ArgumentParser(prog="bingham-bayes", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="Bingham distribution demo (normaliser, sampling, fit)")
    demo.add_argument("--concentrations", type=float, nargs="+", default=[-60.0, -10.0, 0.0])
    demo.add_argument("--n", type=int, default=100_000, help="number of samples")
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit status.
    """
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    return args.func(args)
