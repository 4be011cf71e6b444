"""``riskplan train``: train MP-RBFN on an OCP data set and write a self-describing checkpoint."""

from __future__ import annotations

import argparse
import json
import sys
import time


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("train", help="train MP-RBFN (ridge init + AdamW)",
                              description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="data set directory (riskplan dataset generate)")
    p.add_argument("--out", required=True, help="checkpoint to write (e.g. riskplan/data/mprbfn.pt)")
    p.add_argument("--minutes", type=float, default=30.0,
                   help="AdamW time budget [min] (default 30; 0: ridge only)")
    p.add_argument("--epochs", type=int, default=2000, help="AdamW epoch limit (default 2000)")
    p.add_argument("--batch-size", type=int, default=None, help="AdamW batch size")
    p.add_argument("--lr", type=float, default=None, help="AdamW peak learning rate")
    p.add_argument("--kernels", type=int, default=2048, help="number of kernels K (default 2048)")
    p.add_argument("--rank", type=int, default=64,
                   help="rank of the factorised output layer (default 64; 0: full W as in the paper)")
    p.add_argument("--low-rank", choices=("reduced", "pca"), default="reduced",
                   help="how the ridge fit solves the factorised layer: reduced-rank regression in the "
                        "loss metric (default) or the projection on the residual's principal subspace")
    p.add_argument("--no-refit", action="store_true",
                   help="do not re-solve the output layer by ridge after AdamW (default: refit, kept "
                        "if it lowers the validation loss)")
    p.add_argument("--no-fold", action="store_true",
                   help="do not fold the mirror symmetry (default: queries with yf < 0 are mirrored)")
    p.add_argument("--v0-edges", default="7,14,21",
                   help="inner speed-bin edges [m/s], comma separated, one expert per bin "
                        "(default 7,14,21; empty: one bin). With --no-fold and no edges: one MP-RBFN "
                        "as in the paper")
    p.add_argument("--no-mirror", action="store_true",
                   help="do not add mirror images (only used with --no-fold)")
    p.add_argument("--max-shards", type=int, default=None, help="use only the first shards")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--init", default=None,
                   help="continue from this checkpoint (ridge refit of W, then AdamW)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)


def _log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _train(args: argparse.Namespace) -> int:
    from riskplan.cli import UserError

    if args.minutes < 0 or args.epochs < 0 or args.kernels <= 0 or args.threads <= 0 or args.rank < 0:
        raise UserError("--minutes, --epochs, --rank must be >= 0 and --kernels, --threads positive")
    from dataclasses import replace

    from riskplan.primitives.dataset import load_dataset
    from riskplan.primitives.network import NetworkConfig
    from riskplan.primitives.piecewise import PiecewiseConfig
    from riskplan.primitives.train import TrainConfig, train_and_save

    try:  # before the (large) data set is read
        net_cfg = NetworkConfig(n_kernels=args.kernels, rank=args.rank)
        edges = tuple(float(x) for x in args.v0_edges.split(",") if x.strip())
        pw = PiecewiseConfig(fold=not args.no_fold, v0_edges=edges)
    except ValueError as exc:
        raise UserError(f"--kernels/--rank/--v0-edges: {exc}") from None
    if not pw.fold and pw.n_experts == 1:
        pw = None
    try:
        data = load_dataset(args.data, max_shards=args.max_shards)
    except (FileNotFoundError, ValueError) as exc:  # ValueError: a corrupt shard (DatasetError)
        raise UserError(str(exc)) from None
    cfg = TrainConfig(minutes=args.minutes, epochs=args.epochs, mirror=not args.no_mirror,
                      threads=args.threads, seed=args.seed, low_rank=args.low_rank,
                      refit=not args.no_refit)
    if args.batch_size:
        cfg = replace(cfg, batch_size=args.batch_size)
    if args.lr:
        cfg = replace(cfg, lr=args.lr)
    _log(f"data: {len(data)} kept solutions from {data.stats['shards']} shards "
         f"({data.stats['solves']} solves), sha256 {data.sha256[:16]}")
    init = None
    if args.init:
        from riskplan.primitives.model import load_model

        try:
            init_model = load_model(args.init)
        except (FileNotFoundError, ValueError) as exc:
            raise UserError(str(exc)) from exc
        init = init_model.net
        pw = getattr(init, "pw", None)       # a warm start keeps the checkpoint's fold and bins
        _log(f"continuing from {args.init}")
    res = train_and_save(data, args.out, cfg, net_cfg, str(args.data),
                         log=_log, progress=not args.no_progress, init=init,
                         init_meta=init_model.meta if args.init else None, piecewise=pw)
    print(json.dumps(res["metrics"]["network"]))
    return 0
