"""Generator switches shared by every command that samples motion (`generate`, `evaluate`, ...).

Method issues add their flags here once, and every sampling command gets them. No heavy imports at
module level: these run while the command-line parser is built.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from trustmotion.errors import TrustmotionError


def add_generator_arguments(p: argparse.ArgumentParser, *, model_default: str = "dip") -> None:
    g = p.add_argument_group("generator")
    g.add_argument("--model", default=model_default,
                   help=f"dip, mdm, or a path to a generator .safetensors (default {model_default})")
    g.add_argument("--guidance", type=float, default=None, help="classifier-free guidance scale (model default)")
    g.add_argument("--steps", type=int, default=None, help="sampling steps (model default: DiP 10, MDM 50)")
    g.add_argument("--sampler", choices=["ddpm", "ddim"], default="ddpm",
                   help="ddpm (default: ancestral sampling, as the models were measured) or ddim (deterministic "
                        "given the seed's starting noise)")
    g.add_argument("--precision", choices=["fp32", "bf16-autocast", "bf16", "auto"], default="fp32",
                   help="fp32 (default, the reference path); bf16 runs a bf16 copy of the network (faster on "
                        "CPUs with AVX512-BF16 or AMX and on GPUs, slower where bf16 is emulated); auto: bf16 "
                        "where it is native, else fp32")
    g.add_argument("--attention", choices=["sdpa", "auto"], default="auto",
                   help="auto (default): batched products instead of SDPA where they are faster (bf16, short "
                        "sequences, large batches: DiP's batched shapes); sdpa: always SDPA")
    g.add_argument("--device", default="cpu",
                   help="where the generator runs: cpu (default), cuda, cuda:N or mps; the text encoder "
                        "stays on the CPU")
    add_realign_arguments(p)


def check_generator_arguments(args: argparse.Namespace) -> None:
    if args.steps is not None and args.steps < 1:
        raise TrustmotionError(f"--steps must be positive, got {args.steps}")


def add_realign_arguments(p: argparse.ArgumentParser) -> None:
    """ReAlign's switches (reward-gradient guidance, trustmotion.methods.realign); also for other commands."""
    g = p.add_argument_group("ReAlign (reward-guided sampling)")
    g.add_argument("--realign", action="store_true", help="guide sampling with the step-aware reward model")
    g.add_argument("--realign-text-weight", type=float, default=None, metavar="MU",
                   help="text-to-motion reward weight mu (default: chosen on val, 3000 for DiP, 1000 for MDM)")
    g.add_argument("--realign-motion-weight", type=float, default=None, metavar="ETA",
                   help="motion-to-motion reward weight eta (default 0; above 0 needs the retrieval index)")
    g.add_argument("--realign-steps", default=None, metavar="A:B",
                   help="fraction of the sampling steps guided, 0 = first (noisiest) to 1 = last (default 0:1)")
    g.add_argument("--reward", type=Path, default=None, metavar="PATH",
                   help="reward model bundle, checkpoint or run folder (default: the bundled one)")
    g.add_argument("--reward-index-data", type=Path, default=None, metavar="DIR",
                   help="corpus whose train split is the retrieval database (default: the reward's training corpus)")


def realign_from_args(args: argparse.Namespace, arch: str):  # noqa: ANN201 - ReAlign or None
    """The ReAlign object the switches ask for, or None without --realign (other switches then refused);
    weights not given are val's choice for the generator architecture ``arch``."""
    from trustmotion.errors import TrustmotionError

    extra = [name for name in ("realign_text_weight", "realign_motion_weight", "realign_steps", "reward",
                               "reward_index_data") if getattr(args, name) is not None]
    if not args.realign:
        if extra:
            raise TrustmotionError(f"--{extra[0].replace('_', '-')} needs --realign")
        return None
    from trustmotion.methods.realign import ReAlign, ReAlignConfig, parse_step_range

    given = {"text_weight": args.realign_text_weight, "motion_weight": args.realign_motion_weight,
             "step_range": None if args.realign_steps is None else parse_step_range(args.realign_steps)}
    given = {k: v for k, v in given.items() if v is not None}
    return ReAlign.from_files(args.reward, args.reward_index_data, ReAlignConfig.for_generator(arch, **given),
                              progress=True)



def generator_from_args(args: argparse.Namespace):  # noqa: ANN201 - (Generator, run, ReAlign | None)
    """The generator these switches name, its ``generate``-like call (ReAlign-guided when asked) and the
    ReAlign object (None without --realign)."""
    from trustmotion.generation.pipeline import load_generator
    from trustmotion.runtime import emulated_bf16_note

    check_generator_arguments(args)
    gen = load_generator(str(args.model), precision=args.precision, attention=args.attention, device=args.device)
    note = emulated_bf16_note(gen.precision, gen.device)
    if note is not None:
        print(note, file=sys.stderr)
    realign = realign_from_args(args, gen.arch)
    run = gen.generate if realign is None else (lambda *a, **k: realign.generate(gen, *a, **k))
    return gen, run, realign


def evaluation_generator(args: argparse.Namespace) -> Callable[[list[str], list[int], int], list[Any]]:
    """The protocol's ``generate(texts, lengths, seed) -> [(T_i, 263) features]`` for these switches."""
    gen, run, realign = generator_from_args(args)

    def generate(texts: list[str], lengths: list[int], seed: int) -> list[Any]:
        return run(list(texts), [int(n) for n in lengths], seed=seed, guidance=args.guidance, steps=args.steps,
                   sampler=args.sampler).features

    parts = [f"{gen.path.name} ({gen.arch}, step {gen.step})", f"guidance {args.guidance or gen.default_guidance}",
             f"steps {args.steps or gen.default_steps}", args.sampler,
             gen.precision if args.precision != "auto" else f"{gen.precision} (auto)"]
    if args.attention != "auto":
        parts.append(f"attention {args.attention}")
    if args.device != "cpu":
        parts.append(f"device {args.device}")
    if realign is not None:
        c = realign.config_for(gen)
        parts.append(f"ReAlign mu={c.text_weight} eta={c.motion_weight} steps={c.step_range}")
    generate.description = ", ".join(parts)  # type: ignore[attr-defined]
    return generate
