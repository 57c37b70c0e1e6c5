"""``aco-bench report``: ``index.md`` + a self-contained ``index.html`` (PNGs embedded as base64) + the
PNGs, from the finished runs of the results store that match the filters, one section per profile:

1. Table 1 (IL): success rate and route completion [%], encoder × IL fraction, mean ± std over seeds,
   best mean per column in bold; the same for frozen backbones when there are such runs.
2. Robust aggregates (rliable): IQM + 95 % stratified-bootstrap CIs per encoder, probability of
   improvement over ``random`` and over ``--baseline``.
3. RL: route-completion curves (fine-tuned and frozen) from the store's ``curves`` table.
4. Termination causes and infractions per encoder (stacked bars).
5. Provenance of every run (code version, encoder hash, renderer, device, profile).
"""

from __future__ import annotations

import base64
import datetime as dt
import html
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from aco_bench.errors import ConfigError
from aco_bench.report import plots
from aco_bench.report.data import RunSummary, load_runs
from aco_bench.report.robust import improvement_over, iqm_intervals, score_matrices
from aco_bench.report.tables import Table, encoder_order, format_cell, table1
from aco_bench.results.store import ResultsStore
from aco_bench.utils.io import atomic_write_bytes, atomic_write_text

METRICS = (("success_rate", "success rate"), ("route_completion", "route completion"))


@dataclass(frozen=True)
class ReportRequest:
    store: str | os.PathLike[str]
    out: str | os.PathLike[str]
    where: dict[str, Any] = field(default_factory=dict)  # runs(**where); status defaults to finished
    baselines: tuple[str, ...] = ("random",)  # probability of improvement over each (when present)
    title: str = "aco-bench report"
    note: str | None = None  # a paragraph under the title (e.g. where the numbers come from)
    reps: int = 2000  # bootstrap replications


@dataclass(frozen=True)
class ReportResult:
    out: Path
    runs: int
    tables: dict[tuple[str, str, bool], Table]  # (profile, metric, freeze) → table
    files: tuple[Path, ...]


# ---------------------------------------------------------------------------- a tiny document model
@dataclass
class _Doc:
    blocks: list[tuple] = field(default_factory=list)
    images: dict[str, bytes] = field(default_factory=dict)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, header: list[str], rows: list[list[str]], bold: list[list[bool]] | None = None) -> None:
        self.blocks.append(("table", header, rows, bold or [[False] * len(r) for r in rows]))

    def img(self, name: str, png: bytes, alt: str) -> None:
        self.images[name] = png
        self.blocks.append(("img", name, alt))

    def markdown(self) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "table":
                _, header, rows, bold = b
                out.append("| " + " | ".join(header) + " |\n| " + " | ".join("---" for _ in header) + " |")
                for r, bm in zip(rows, bold):
                    out[-1] += "\n| " + " | ".join(f"**{c}**" if m else c for c, m in zip(r, bm)) + " |"
            elif b[0] == "img":
                out.append(f"![{b[2]}]({b[1]})")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        e = html.escape
        body = []
        for b in self.blocks:
            if b[0] == "h":
                body.append(f"<h{b[1]}>{e(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                body.append(f"<p>{_inline(b[1])}</p>")
            elif b[0] == "table":
                _, header, rows, bold = b
                t = ["<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header) + "</tr></thead><tbody>"]
                for r, bm in zip(rows, bold):
                    t.append("<tr>" + "".join(f"<td><b>{e(c)}</b></td>" if m else f"<td>{e(c)}</td>"
                                              for c, m in zip(r, bm)) + "</tr>")
                body.append("".join(t) + "</tbody></table>")
            elif b[0] == "img":
                data = base64.b64encode(self.images[b[1]]).decode("ascii")
                body.append(f'<figure><img alt="{e(b[2])}" src="data:image/png;base64,{data}"></figure>')
        style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
                 "table{border-collapse:collapse;margin:1em 0;font-size:90%}"
                 "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f3f3f3}"
                 "img{max-width:100%}code{background:#f3f3f3;padding:0 3px}")
        return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{e(title)}</title>"
                f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def _inline(text: str) -> str:
    """HTML of a paragraph with `code` spans."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


# ---------------------------------------------------------------------------- the report
def _label(r: RunSummary) -> str:
    return r.encoder + (" (frozen)" if r.freeze else "")


def build_report(req: ReportRequest) -> ReportResult:
    """Write the report for ``req``; a ConfigError when no run matches."""
    store_path = Path(req.store)
    if not store_path.is_file():
        raise ConfigError(f"no results store at {store_path}; run `aco-bench run ...` or `aco-bench sweep ...` first")
    runs = load_runs(ResultsStore(store_path), req.where)
    if not runs:
        shown = ", ".join(f"{k}={v}" for k, v in {"status": "finished", **req.where}.items())
        raise ConfigError(f"no runs in {store_path} match {shown}: nothing to report")
    doc = _Doc()
    doc.h(1, req.title)
    if req.note:
        doc.p(req.note)
    doc.p(f"Generated {dt.datetime.now(dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} from `{store_path}` "
          f"({len(runs)} runs; filters: {', '.join(f'{k}={v}' for k, v in req.where.items()) or 'none'}). "
          "Success rate and route completion are in %, mean ± std over seeds (sample std; 0 with one seed); "
          "bold: the best mean of each column.")
    tables: dict[tuple[str, str, bool], Table] = {}
    for profile in sorted({r.run["profile"] for r in runs}):
        prof_runs = [r for r in runs if r.run["profile"] == profile]
        doc.h(2, f"Profile `{profile}`")
        _il_section(doc, prof_runs, profile, req, tables)
        _rl_section(doc, prof_runs, profile)
        _outcomes_section(doc, prof_runs, profile)
    _provenance(doc, runs)
    out = Path(req.out)
    files = []
    for name, png in doc.images.items():
        atomic_write_bytes(out / name, png)
        files.append(out / name)
    atomic_write_text(out / "index.md", doc.markdown())
    atomic_write_text(out / "index.html", doc.html(req.title))
    files += [out / "index.md", out / "index.html"]
    return ReportResult(out, len(runs), tables, tuple(files))


def _il_section(doc: _Doc, runs: list[RunSummary], profile: str, req: ReportRequest,
                tables: dict[tuple[str, str, bool], Table]) -> None:
    il = [r for r in runs if r.run["task"] == "il"]
    if not il:
        return
    for freeze in (False, True):
        for metric, name in METRICS:
            t = table1(il, metric, freeze)
            if t is None:
                continue
            tables[(profile, metric, freeze)] = t
            doc.h(3, f"IL {name} [%]{' — frozen backbone' if freeze else ''} (Table 1 layout)")
            seeds = sorted({int(r.run["seed"]) for r in il if r.freeze == freeze})
            header = ["encoder"] + [f"{f * 100:g} %" for f in t.columns]
            rows = [[e] + [format_cell(t.cells[e].get(f)) for f in t.columns] for e in t.rows]
            bold = [[False] + [e in t.best[f] and f in t.cells[e] for f in t.columns] for e in t.rows]
            doc.table(header, rows, bold)
            ns = sorted({c.n for fr in t.cells.values() for c in fr.values()})
            doc.p(f"Columns: IL fraction of the demonstrations. Seeds {', '.join(map(str, seeds))} "
                  f"({'/'.join(map(str, ns))} per cell); episodes per run: "
                  f"{'/'.join(map(str, sorted({r.n for r in il if r.freeze == freeze})))}.")
        _robust(doc, il, profile, freeze, req)


def _robust(doc: _Doc, il: list[RunSummary], profile: str, freeze: bool, req: ReportRequest) -> None:
    intervals, pois = {}, {}
    for metric, name in METRICS:
        mats = score_matrices(il, metric, freeze)
        if not mats:
            return
        intervals[name] = iqm_intervals(mats, reps=req.reps)
        for base in req.baselines:
            pois[(name, base)] = improvement_over(mats, base, reps=req.reps)
    order = encoder_order(set(intervals[METRICS[0][1]]))
    tag = " — frozen backbone" if freeze else ""
    doc.h(3, f"Robust aggregates (rliable){tag}")
    any_mat = score_matrices(il, "success_rate", freeze)
    shape = next(iter(any_mat.values())).shape
    doc.p(f"IQM over (seed × IL fraction) scores with 95 % stratified-bootstrap CIs ({req.reps} replications; "
          f"{shape[1]} fractions common to all encoders). P(X > Y): probability that a run of X beats a run of Y "
          "on a fraction, averaged over fractions (rliable).")
    header = ["encoder", "runs × fractions"] + [f"IQM {n} [%] [95 % CI]" for _, n in METRICS]
    rows = []
    for e in order:
        iv = [intervals[n][e] for _, n in METRICS]
        rows.append([e, f"{iv[0].runs} × {iv[0].tasks}"]
                    + [f"{100 * i.point:.1f} [{100 * i.low:.1f}, {100 * i.high:.1f}]" for i in iv])
    doc.table(header, rows)
    slug = f"{profile}{'_frozen' if freeze else ''}"
    doc.img(f"iqm_{slug}.png", plots.iqm_png({f"IQM {n}": intervals[n] for _, n in METRICS}, order),
            f"IQM per encoder, {profile}{tag}")
    for base in req.baselines:
        if not any(pois[(n, base)] for _, n in METRICS):
            doc.p(f"Probability of improvement over `{base}`: needs `{base}` and at least one other encoder "
                  "on the common fractions; not available here.")
            continue
        doc.h(4, f"Probability of improvement over `{base}`{tag}")
        encs = [e for e in order if e in pois[(METRICS[0][1], base)]]
        doc.table(["encoder"] + [f"P({{enc}} > {base}), {n} [95 % CI]".replace("{enc}", "X") for _, n in METRICS],
                  [[e] + [f"{pois[(n, base)][e].point:.2f} [{pois[(n, base)][e].low:.2f}, "
                          f"{pois[(n, base)][e].high:.2f}]" for _, n in METRICS] for e in encs])
        doc.img(f"poi_{slug}_over_{base}.png", plots.poi_png(pois[("success rate", base)], base),
                f"probability of improvement over {base} (success rate)")


def _rl_section(doc: _Doc, runs: list[RunSummary], profile: str) -> None:
    rl = [r for r in runs if r.run["task"] == "rl"]
    if not rl:
        return
    doc.h(3, "RL (PPO): route completion vs environment steps")
    for freeze in (False, True):
        groups: dict[str, list[dict[int, float]]] = {}
        for r in rl:
            if r.freeze != freeze:
                continue
            pts = {int(c["env_steps"]): float(c["route_completion"] or 0.0) for c in r.curve}
            if pts:
                groups.setdefault(r.encoder, []).append(pts)
        if groups:
            what = "frozen backbone" if freeze else "fine-tuned"
            doc.img(f"rl_curves_{profile}_{'frozen' if freeze else 'finetuned'}.png",
                    plots.curves_png(groups, f"PPO ({what}), profile {profile}: mean ± std over seeds"),
                    f"RL curves, {what}")
    rows = []
    for label in encoder_order({_label(r) for r in rl}):
        rs = [r for r in rl if _label(r) == label]
        from aco_bench.report.tables import cell_stat

        rc, sr = cell_stat([r.route_completion for r in rs]), cell_stat([r.success_rate for r in rs])
        rows.append([label, str(len(rs)), format_cell(rc), format_cell(sr)])
    doc.table(["encoder", "seeds", "final route completion [%]", "final success rate [%]"], rows)


def _outcomes_section(doc: _Doc, runs: list[RunSummary], profile: str) -> None:
    doc.h(3, "Termination causes and infractions")
    for task in ("il", "rl"):
        tr = [r for r in runs if r.run["task"] == task]
        if not tr:
            continue
        causes: dict[str, Counter] = {}
        infr: dict[str, Counter] = {}
        episodes: Counter = Counter()
        for r in tr:
            causes.setdefault(_label(r), Counter()).update(r.causes)
            infr.setdefault(_label(r), Counter()).update(r.infractions)
            episodes[_label(r)] += r.n
        order = encoder_order(set(causes))
        per_ep = {k: Counter({n: v / max(episodes[k], 1) for n, v in c.items()}) for k, c in infr.items()}
        doc.img(f"causes_{profile}_{task}.png",
                plots.stacked_png(causes, f"{task.upper()}: how episodes ended ({profile})", "episodes [%]", True,
                                  order), f"termination causes, {task}")
        doc.img(f"infractions_{profile}_{task}.png",
                plots.stacked_png(per_ep, f"{task.upper()}: infractions per episode ({profile})",
                                  "infractions per episode", False, order), f"infractions, {task}")
        keys = sorted({k for c in causes.values() for k in c})
        doc.table([f"{task} encoder", "episodes"] + keys,
                  [[k, str(episodes[k])] + [str(causes[k][c]) for c in keys] for k in order])


def _provenance(doc: _Doc, runs: list[RunSummary]) -> None:
    doc.h(2, "Provenance")
    rows = []
    for r in runs:
        x = r.run
        when = (dt.datetime.fromtimestamp(x["finished_at"], dt.timezone.utc).strftime("%Y-%m-%d %H:%M")
                if x["finished_at"] else "")
        rows.append([x["run_key"], x["task"], _label(r), "" if x["il_fraction"] is None else f"{x['il_fraction']:g}",
                     str(x["seed"]), x["profile"], str(x["code_version"] or ""), str(x["encoder_hash"] or ""),
                     str(x["renderer"] or ""), str(x["device"] or ""), str(r.n), when])
    doc.table(["run", "task", "encoder", "IL fraction", "seed", "profile", "code version", "encoder hash",
               "renderer", "device", "episodes", "finished (UTC)"], rows)
