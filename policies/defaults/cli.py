"""``haoi models``: the shipped default models: list, verify, pack."""

from __future__ import annotations

import argparse

from haoi_envs.cli.outputs import add_overwrite_argument


def register(subparsers) -> None:
    """Adds ``models list``, ``models verify`` and ``models pack``."""
    p = subparsers.add_parser("models", help="the shipped default models: list, verify, pack")
    sub = p.add_subparsers(dest="models_command", metavar="ACTION", required=True)
    ls = sub.add_parser("list", help="what ships, its size and held-out numbers")
    ls.add_argument(
        "--models", default=None, metavar="DIR", help="models folder (default: shipped)"
    )
    ls.set_defaults(func=cmd_list)
    v = sub.add_parser(
        "verify", help="check the checksums and reproduce the recorded held-out numbers"
    )
    v.add_argument("--models", default=None, metavar="DIR", help="models folder (default: shipped)")
    v.add_argument("--files-only", action="store_true", help="checksums and size only")
    v.add_argument(
        "--record",
        default=None,
        metavar="REASON",
        help="re-measure the numbers with this code and record them as the packed models' "
        "(after a change to the code that measures them, not to the models), saying why",
    )
    v.set_defaults(func=cmd_verify)
    k = sub.add_parser("pack", help="pack trained runs as default models (fp16 where harmless)")
    k.add_argument("--lm", required=True, metavar="RUN", help="a 'haoi train lm' run")
    k.add_argument(
        "--imitation",
        nargs="+",
        default=[],
        metavar="CATEGORY=RUN",
        help="'haoi imitate' runs, one per category",
    )
    k.add_argument("--data", required=True, metavar="DIR", help="the build they were trained on")
    k.add_argument(
        "--demos", default=None, metavar="DEMOS", help="the policies' demos root (with --imitation)"
    )
    k.add_argument(
        "--keep-policies",
        default=None,
        metavar="MODELS",
        help="keep the imitation policies of this packed models folder as they are (files, "
        "sample episodes, numbers): pack a retrained language model only",
    )
    k.add_argument("--recipe", required=True, metavar="JSON", help="the recipe file to ship")
    k.add_argument(
        "--eval-report",
        default=None,
        metavar="REPORT",
        help="a 'haoi eval generation' report of the LM (for the model card)",
    )
    k.add_argument("--eval-row", default=None, help="the LM's row in that report")
    k.add_argument("--out", required=True, metavar="DIR", help="models folder to write")
    k.add_argument("--fp32", action="store_true", help="keep every weight in fp32")
    add_overwrite_argument(k, "an existing models folder")
    k.set_defaults(func=cmd_pack)


def cmd_list(args: argparse.Namespace) -> int:
    from policies.defaults import store

    m = store.read_manifest(args.models)
    print(
        f"models folder {store.models_dir(args.models)} ({m['bytes'] / 2**20:.1f} MiB, packed "
        f"at {m['packed_at_commit']})"
    )
    print(f"  language model + tokenizer: lm/  (fp16: {m['fp16'].get('lm')})")
    for c in m["imitation"]:
        r = m["held_out"]["imitation"].get(c)
        rate = f"held-out success {r['rate']:.2f} ({r['successes']}/{r['episodes']})" if r else ""
        print(f"  imitation policy {c:<11} imitation/{c}/  {rate}")
    print(f"model card: {store.models_dir(args.models) / store.CARD_FILE}")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    from policies.defaults import store
    from policies.defaults.verify import record_numbers, verify

    if args.record is not None:
        if args.files_only:
            from haoi_envs.errors import InvalidArgumentError

            raise InvalidArgumentError("--record measures the numbers; drop --files-only")
        record_numbers(args.models, reason=args.record)
        print(f"recorded the numbers measured now in {store.models_dir(args.models)}")
    r = verify(args.models, numbers=not args.files_only)
    print(
        f"files: {'OK' if not r.file_problems else 'FAILED'} ({r.bytes / 2**20:.1f} MiB of at "
        f"most {store.SIZE_LIMIT_BYTES / 2**20:.0f} MiB)"
    )
    for p in r.file_problems:
        print(f"  {p}")
    if r.measured is not None:
        m = r.measured
        print(
            f"tokenizer MPJPE {m['tokenizer_mpjpe_mm']:.2f} mm; LM physics "
            f"{m['lm_physics']['successes']}/{m['lm_physics']['n']}; policies "
            + ", ".join(f"{c} {v['successes']}/{v['n']}" for c, v in m["policy_success"].items())
        )
        print(f"numbers: {'OK' if not r.number_problems else 'FAILED'}")
        for p in r.number_problems:
            print(f"  {p}")
    return 0 if r.ok else 1


def cmd_pack(args: argparse.Namespace) -> int:
    import os

    from haoi_envs.errors import InvalidArgumentError
    from policies.defaults.pack import PackConfig, pack

    if os.path.exists(args.out) and not args.overwrite:
        raise InvalidArgumentError(f"--out {args.out!r} exists; pass --overwrite to replace it")
    if args.keep_policies is None and not args.imitation:
        raise InvalidArgumentError(
            "give the policies either as --imitation CATEGORY=RUN ... (with --demos) or as "
            "--keep-policies MODELS, not neither"
        )
    runs = {}
    for item in args.imitation:
        if "=" not in item:
            raise InvalidArgumentError(f"--imitation {item!r}: expected CATEGORY=RUN")
        c, r = item.split("=", 1)
        from haoi_envs.constants import CATEGORIES
        from haoi_envs.errors import check_choice

        check_choice("category", c, CATEGORIES)
        runs[c] = r
    cfg = PackConfig(
        lm=args.lm,
        imitation=runs,
        data=args.data,
        demos=args.demos,
        out=args.out,
        recipe=args.recipe,
        eval_report=args.eval_report,
        eval_row=args.eval_row,
        half=not args.fp32,
        keep_policies=args.keep_policies,
    )
    m = pack(cfg)
    s = m["sample"]
    print(
        f"packed {len(m['files'])} files, {m['bytes'] / 2**20:.1f} MiB -> {args.out} "
        f"(fp16: {m['fp16']}) in {m['seconds']:.0f} s"
    )
    for k in ("original", "packed"):
        n = s[k]
        print(
            f"  {k:<8} tokenizer MPJPE {n['tokenizer_mpjpe_mm']:.2f} mm, LM physics "
            f"{n['lm_physics']['successes']}/{n['lm_physics']['n']}, policies "
            + ", ".join(f"{c} {v['successes']}/{v['n']}" for c, v in n["policy_success"].items())
        )
    return 0
