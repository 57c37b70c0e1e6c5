"""``aco-bench pretrain``, ``aco-bench probe tsne|cilrs`` and ``aco-bench encoders list``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import typer

if TYPE_CHECKING:
    import numpy as np

    from aco_bench.pretrain.corpus import PairArrays
    from aco_bench.pretrain.profiles import Profile

from aco_bench.errors import AcoBenchError
from aco_bench.paths import run_root


def _threads(n: int) -> None:
    if n > 0:
        import torch

        torch.set_num_threads(n)


def pretrain_command(
    method: str = typer.Option(..., "--method", help="aco | moco | autoencoder"),
    corpus: str = typer.Option(
        "sim", "--corpus",
        help="Frame corpus: sim (the noisy expert driving generated towns, never the test town, all weathers), "
        "synthetic (procedural roads, seconds to make) or DIR (a folder of driving videos sampled at 1 fps, "
        "or image sequences).",
    ),
    labelled: str = typer.Option("sim", "--labelled", help="IDM labelled pairs at 10 Hz with steering: sim | synthetic"),
    profile: str = typer.Option("quick", "--profile", help="smoke | quick | paper"),
    arch: str = typer.Option("resnet34", "--arch", help="resnet18 | resnet34 | resnet50"),
    device: str = typer.Option("auto", "--device", help="auto | cpu | cuda"),
    seed: int = typer.Option(0, "--seed"),
    run_dir: Optional[Path] = typer.Option(None, "--run-dir", help="Run directory (default: $ACO_BENCH_RUNS or ./runs)."),
    set_: Optional[list[str]] = typer.Option(None, "--set", help="Override a profile setting, KEY=VALUE (repeatable), e.g. crop_flip=true."),
    threads: int = typer.Option(0, "--threads", help="torch CPU threads (0: torch's default)."),
    force: bool = typer.Option(False, "--force", help="Retrain even if an identical run exists."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars."),
) -> None:
    """Pretrain an encoder (ACO, MoCo or autoencoder) and register it for --encoder METHOD."""
    from aco_bench.pretrain.profiles import parse_overrides
    from aco_bench.pretrain.run import pretrain

    _threads(threads)
    result = pretrain(
        method, profile=profile, corpus=corpus, labelled=labelled, arch=arch, device=device, seed=seed,
        run_dir=run_root(run_dir), overrides=parse_overrides(set_), progress=not quiet, force=force,
    )
    rep = result.report
    typer.echo(f"{'reused' if result.reused else 'wrote'} {result.checkpoint}")
    if "idm" in rep:
        idm = rep["idm"]
        typer.echo(f"IDM held-out L1 (normalised steering): flow {idm['heldout_l1_flow']:.4f}, "
                   f"RGB {idm.get('heldout_l1_rgb', float('nan')):.4f}, constant {idm['heldout_l1_constant']:.4f}")
    pl = (rep.get("pseudo_labels") or {}).get("vs_hidden_ground_truth")
    if pl:
        typer.echo(f"pseudo labels vs hidden ground truth: L1 {pl['l1']:.4f} (constant {pl['l1_constant']:.4f}), "
                   f"direction agreement {pl['direction_agreement']:.3f}")
    if "train" in rep:
        k0, k1 = rep["train"]["knn_first"], rep["train"]["knn_last"]
        typer.echo(f"kNN steering L1: {k0['knn_l1']:.4f} at step 0 → {k1['knn_l1']:.4f} at step {k1['step']}")
    typer.echo(f"load it with --encoder {method} (arch {arch}) or --encoder checkpoint:{result.checkpoint}")


def tsne_command(
    encoder: str = typer.Option(..., "--encoder", help="Encoder name, e.g. aco, moco, random, checkpoint:PATH."),
    out: Path = typer.Option(..., "--out", help="PNG to write."),
    corpus: str = typer.Option("sim", "--corpus", help="sim | synthetic (held-out labelled drives) | DIR (labelled by the newest IDM)."),
    profile: str = typer.Option("quick", "--profile", help="Profile giving the frame size and probe-set size."),
    arch: str = typer.Option("resnet34", "--arch", help="resnet18 | resnet34 | resnet50 | auto"),
    device: str = typer.Option("auto", "--device"),
    seed: int = typer.Option(0, "--seed"),
    per_class: int = typer.Option(200, "--per-class", help="Frames per class (left/straight/right)."),
    run_dir: Optional[Path] = typer.Option(None, "--run-dir"),
    threads: int = typer.Option(0, "--threads"),
    quiet: bool = typer.Option(False, "--quiet"),
) -> None:
    """t-SNE of encoder features for left / straight / right frames (the paper's Fig. 6)."""
    from aco_bench.encoders import load_encoder
    from aco_bench.pretrain.profiles import get_profile
    from aco_bench.pretrain.run import frames_cache, make_pair_source
    from aco_bench.pretrain.corpus import materialise
    from aco_bench.pretrain.tsne import tsne_probe

    _threads(threads)
    prof = get_profile(profile)
    rd = run_root(run_dir)
    enc = load_encoder(encoder, arch=arch, device=device, run_dir=rd)
    if corpus in ("synthetic", "sim"):
        pairs = materialise(make_pair_source(corpus, "probe", prof, seed), prof.size, frames_cache(rd), "probe", not quiet)
        assert pairs.steer is not None
        steer = pairs.steer
    else:
        pairs, steer = _dir_probe(corpus, prof, seed, rd, device, quiet)
    rep = tsne_probe(enc, pairs.frames, steer, out, f"{encoder} ({enc.metadata['arch']}) on {Path(corpus).name}", seed, per_class)
    rep.update(encoder=encoder, weights_hash=enc.metadata["weights_hash"], corpus=corpus)
    typer.echo(json.dumps(rep))


def cilrs_probe_command(
    run_key: str = typer.Argument(..., help="An IL run's key (`aco-bench results` lists them)."),
    per_group: int = typer.Option(200, "--per-group", help="Frames probed per group."),
    fmt: str = typer.Option("table", "--format", help="table | json"),
    run_dir: Optional[Path] = typer.Option(None, "--run-dir"),
    store: Optional[Path] = typer.Option(None, "--store", help="Results database (default RUN_DIR/results.sqlite)."),
    threads: int = typer.Option(0, "--threads"),
) -> None:
    """A trained CILRS policy's outputs against the expert's labels on its own training frames:
    standing starts, standing while the expert goes or waits, moving."""
    from aco_bench.il.diagnose import action_probe, format_probe, load_run_model
    from aco_bench.results.store import ResultsStore, default_store_path

    if fmt not in ("table", "json"):
        raise typer.BadParameter(f"--format must be table or json, got {fmt!r}")
    _threads(threads)
    rd = run_root(run_dir)
    model, dataset = load_run_model(ResultsStore(store or default_store_path(rd)), run_key, rd)
    try:
        report = action_probe(model, dataset, per_group=per_group)
    finally:
        dataset.close()
    typer.echo(json.dumps(report) if fmt == "json" else format_probe(report))


def _dir_probe(corpus: str, prof: "Profile", seed: int, rd: Path, device: str, quiet: bool) -> tuple["PairArrays", "np.ndarray"]:
    """Frames from a folder, labelled by the newest IDM whose frame size matches the profile."""
    from aco_bench.encoders.backbones import resolve_device
    from aco_bench.encoders.pretrained import pretrain_root
    from aco_bench.pretrain.corpus import materialise
    from aco_bench.pretrain.idm import label_to_steer, load_idm, pseudo_label
    from aco_bench.pretrain.run import _flow_estimator, frames_cache, make_pair_source

    dev = resolve_device(device)
    candidates = sorted(pretrain_root(rd).glob("idm-*/idm.pt"), key=lambda p: p.stat().st_mtime, reverse=True)
    for path in candidates:
        model, meta = load_idm(path, dev)
        if list(meta.get("image_size", [])) == list(prof.size):
            pairs = materialise(make_pair_source(corpus, "corpus", prof, seed), prof.size, frames_cache(rd), "corpus", not quiet)
            return pairs, label_to_steer(pseudo_label(model, pairs, _flow_estimator(prof, dev), dev, progress=not quiet))
    raise AcoBenchError(
        f"labelling frames from {corpus} needs an IDM for {prof.size[0]}x{prof.size[1]} frames under {pretrain_root(rd)}; "
        f"run `aco-bench pretrain --method aco --profile {prof.name}` first, or use --corpus synthetic"
    )


def list_command(run_dir: Optional[Path] = typer.Option(None, "--run-dir")) -> None:
    """List encoder names and the pretrained runs that the names resolve to."""
    from aco_bench.encoders import REGISTRY, list_pretrained

    for entry in REGISTRY.values():
        name = f"{entry.name}:PATH" if entry.takes_path else entry.name
        typer.echo(f"{name:<16} {entry.summary}  (also {name.replace(':PATH', '-bn:PATH') if entry.takes_path else name + '-bn'})")
    runs = list_pretrained(run_root(run_dir))
    typer.echo(f"\npretrained runs under {run_root(run_dir) / 'pretrain'}: {len(runs)}")
    for m in runs:
        typer.echo(f"  {m['method']:<12} {m['arch']:<9} {m.get('profile', '?'):<6} {m['created']}  {m['dir']}")


def register(app: typer.Typer) -> None:
    app.command("pretrain", help="Pretrain an encoder: corpus → flow → IDM → pseudo labels → ACO / MoCo / autoencoder.")(pretrain_command)
    probe = typer.Typer(help="Probes of encoder features and trained policies.", no_args_is_help=True)
    probe.command("tsne")(tsne_command)
    probe.command("cilrs")(cilrs_probe_command)
    app.add_typer(probe, name="probe")
    encoders = typer.Typer(help="The encoder registry.", no_args_is_help=True)
    encoders.command("list")(list_command)
    app.add_typer(encoders, name="encoders")

