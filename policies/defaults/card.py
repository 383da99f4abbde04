"""The model card of the shipped default models, written from their manifest."""

from __future__ import annotations

GEN_METRICS = (
    ("fid", "FID"),
    ("mmdist", "MMDist"),
    ("r_precision_top1", "R@1"),
    ("ade_mm", "ADE mm"),
    ("fde_mm", "FDE mm"),
    ("physics_success", "Physics"),
)


def _fmt(v) -> str:
    if isinstance(v, dict):
        m, i = v.get("mean"), v.get("interval")
        return "-" if m is None else (f"{m:.3f}" if i is None else f"{m:.3f} ± {i:.3f}")
    return "-" if v is None else f"{v:.3f}"


def _in_order(d: dict) -> list:
    """The items of a dict keyed by category (or ``"lm"``) in the project's category order, the
    language model first, so a card reads the same from a manifest read back from disk (sorted
    keys) as from one built in memory."""
    from haoi_envs.constants import CATEGORIES

    rank = {c: k for k, c in enumerate(("lm", *CATEGORIES))}
    return sorted(d.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0]))


def model_card(manifest: dict) -> str:
    """Markdown: what ships, how it was made, and its held-out numbers."""
    s = manifest["sample"]
    lines = [
        "# haoi default models",
        "",
        "Made by the commands of `recipe.json` (data build, training, `haoi models pack`), packed "
        f"at commit `{manifest['packed_at_commit']}` on {manifest['created']}. "
        f"{manifest['bytes'] / 2**20:.1f} MiB in all; large weight matrices in fp16 where that "
        f"does not move the held-out numbers (fp16: {dict(_in_order(manifest['fp16']))}).",
        "",
        "| model | what | where |",
        "|---|---|---|",
        "| tokenizer | hierarchical VQ-VAE <g, l, r, j> (MANO-like hand, articulated object) | "
        "`lm/tokenizer/` |",
        "| language model | small decoder-only transformer, MiniLM instruction prefix, object "
        "point features; generation, prediction, interpolation | `lm/` |",
    ]
    for c, info in _in_order(manifest["imitation"]):
        lines.append(
            f"| imitation, {c} | DAgger policy (SB3 ActorCriticPolicy) for "
            f"`{info['env_id']}` | `imitation/{c}/` |"
        )
    lines += [
        "",
        "Held-out means test-split object instances, never seen in training: "
        + ", ".join(f"{c} {v}" for c, v in _in_order(manifest["test_instances"]))
        + ".",
        "",
        "## Held-out evaluation",
        "",
    ]
    lm = manifest["held_out"].get("lm", {})
    if lm.get("generation"):
        g = lm["generation"]
        lines += [
            f"`haoi eval generation` on {lm.get('test_sequences')} test sequences "
            f"(report `{lm.get('report')}`; row `{g['row']}`; measured with the runs' fp32 "
            "weights before packing):",
            "",
            "| task | " + " | ".join(n for _, n in GEN_METRICS) + " |",
            "|---|" + "---|" * len(GEN_METRICS),
        ]
        for task in ("generation", "prediction", "interpolation"):
            if task in lm:
                m = lm[task]["metrics"]
                lines.append(
                    f"| {task} | " + " | ".join(_fmt(m.get(k)) for k, _ in GEN_METRICS) + " |"
                )
        lines.append("")
    pol = manifest["held_out"].get("imitation", {})
    if pol:
        lines += [
            "Imitation policies (`haoi eval-policy`, mean actions, test-split episodes of "
            "the demos; the packed weights):",
            "",
            "| category | success | 95% interval | episodes | tracking expert |",
            "|---|---|---|---|---|",
        ]
        for c, r in _in_order(pol):
            lo, hi = r["interval"]
            lines.append(
                f"| {c} | {r['rate']:.3f} | [{lo:.3f}, {hi:.3f}] | {r['episodes']} | "
                f"{r['expert_successes']}/{r['episodes']} |"
            )
        lines.append("")
    o, p = s["original"], s["packed"]
    lines += [
        "## The shipped sample and its recorded numbers",
        "",
        f"`sample/`: {s['sequences']} test sequences and "
        f"{sum(s['episodes'].values())} test episodes. `haoi models verify` (and the tests) "
        "reproduce these numbers with the packed models within the tolerances "
        f"{s['tolerances']}.",
        "",
        *(
            [
                f"The packed column was re-measured at commit `{s['recorded']['commit']}` on "
                f"{s['recorded']['at']} (`haoi models verify --record`): "
                f"{s['recorded']['reason'] or 'no reason given'}.",
                "",
            ]
            if "recorded" in s
            else []
        ),
        "| number | original runs | packed |",
        "|---|---|---|",
        f"| tokenizer MPJPE, mm | {o['tokenizer_mpjpe_mm']:.2f} | {p['tokenizer_mpjpe_mm']:.2f} |",
        f"| LM greedy generation, physics successes | {o['lm_physics']['successes']}/"
        f"{o['lm_physics']['n']} | {p['lm_physics']['successes']}/{p['lm_physics']['n']} |",
    ]
    for c, _ in _in_order(p["policy_success"]):
        a, b = o["policy_success"][c], p["policy_success"][c]
        lines.append(
            f"| imitation {c}, successes | {a['successes']}/{a['n']} | {b['successes']}/{b['n']} |"
        )
    lines += [
        "",
        "## Limits",
        "",
        "Trained on a 168-instance synthetic build (seven categories) on a 2-core CPU: small "
        "models, a short schedule. Generated motions reach the instructed joint target less "
        "often than real ones; `haoi demo` therefore proposes several and keeps the first that "
        "passes the physics check.",
        "",
    ]
    return "\n".join(lines)
