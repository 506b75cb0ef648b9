"""`gazed report`: what a daemon run did, from its `--record` file.

One figure (`report.png`): the head's measured yaw and pitch over time with
the commanded trajectories and the fixation targets, the faces' speaking
scores, and a timeline of moves, skips and fixations; with a ground-truth
turns file also the speaker turns and where the speaker is. And a summary
(`summary.json`): counts of lines, moves, skips, aborted and overlapping
moves, the joints rate, and with the truth the share of each turn the head
pointed at the current speaker.

Pointing at the speaker (needs `--truth`): the speaker's direction is the
centre of its box turned into a yaw with the camera's field of view
(`[camera] hfov_deg`, as `gazed.attention` does), relative to the head's first
measured pose: the truth file describes a replayed scene, so the camera is
static (`mount = "static"`). The head points at the speaker when its measured
yaw is within `tol_deg` (10, as the daemon's turn-taking test) of it; only yaw
is judged (the people of a scene sit side by side). Shares are of time, on a
20 Hz grid of the interpolated joints, over the whole turn and over the turn
after a reaction allowance (`reaction_s`: a 1 s buffer, a 0.5 s scoring tick
and a move must pass before the head can be there).

Faces are matched to the truth's people by the IoU of their boxes (mean over
the record, at least 0.3), so fixations can be checked too: the share of
fixations chosen on the person speaking at that time.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from gazed import paper
from gazed.attention.fixation import pixel_to_angles, softmax
from gazed.evaluation.figures import save as save_figure
from gazed.evaluation.record import Record, Truth, read_record, read_truth
from gazed.jsonsafe import json_safe
from gazed.perception.faces import iou

POINT_TOL_DEG = 10.0
REACTION_S = 2.0
GRID_HZ = 20.0
MATCH_IOU = 0.3


def match_faces(rec: Record, truth: Truth) -> dict[int, int]:
    """Record face id -> truth person, by the mean IoU of its boxes with each person's box."""
    sums: dict[int, Counter] = {}
    counts: Counter = Counter()
    for _, faces in rec.faces:
        for f in faces:
            counts[f.id] += 1
            c = sums.setdefault(f.id, Counter())
            for person, box in truth.people.items():
                c[person] += iou(f.box, box)
    out = {}
    for fid, c in sums.items():
        if not c:
            continue
        person, total = max(c.items(), key=lambda kv: kv[1])
        if total / counts[fid] >= MATCH_IOU:
            out[fid] = person
    return out


def speaker_yaws(truth: Truth, initial_yaw: float, size: tuple[int, int], hfov_deg: float) -> dict[int, float]:
    """Truth person -> absolute head yaw (deg) that looks at the centre of its box."""
    w, h = truth.size or size
    return {p: initial_yaw + pixel_to_angles((b[0] + b[2]) / 2, (b[1] + b[3]) / 2, w, h, hfov_deg)[0]
            for p, b in truth.people.items()}


def _move_spans(rec: Record) -> tuple[list[tuple[float, float | None, dict]], int]:
    """(start t, end t or None, start entry) per move, and how many moves
    started before the previous one ended."""
    spans: list[tuple[float, float | None, dict]] = []
    overlapping = 0
    open_: dict | None = None
    for m in rec.moves:
        if m["event"] == "start":
            if open_ is not None:
                overlapping += 1
                spans.append((open_["t"], None, open_))
            open_ = m
        elif m["event"] == "end" and open_ is not None:
            spans.append((open_["t"], m["t"], open_ | {"_end": m}))
            open_ = None
    if open_ is not None:
        spans.append((open_["t"], None, open_))
    return spans, overlapping


def analyse(rec: Record, truth: Truth | None = None, *, hfov_deg: float = paper.CAMERA_HFOV_DEG,
            size: tuple[int, int] = (640, 480), tol_deg: float = POINT_TOL_DEG,
            reaction_s: float = REACTION_S) -> dict[str, Any]:
    """The summary numbers (and, under "_", what the figure needs)."""
    spans, overlapping = _move_spans(rec)
    durations = [b - a for a, b, _ in spans if b is not None]
    ends = rec.events("end")
    j = rec.joints
    gaps = np.diff(j[:, 0]) if len(j) > 1 else np.zeros(0)
    face_ids = sorted({f.id for _, fs in rec.faces for f in fs})
    t0, t1 = rec.span
    out: dict[str, Any] = {
        "record": str(rec.path),
        "lines": rec.lines,
        "counts": {"faces": len(rec.faces), "fixation": len(rec.fixations), "move": len(rec.moves),
                   "joints": len(j)},
        "other_types": dict(rec.other_types),
        "skipped_bad_lines": len(rec.skipped),
        "bad_lines": [{"line": n, "reason": r} for n, r in rec.skipped[:20]],
        "truncated_last_line": rec.truncated_last_line,
        "span_s": [t0, t1],
        "moves": {
            "started": len(rec.events("start")), "ended": len(ends), "skipped": len(rec.events("skip")),
            "aborted": sum(1 for e in ends if "aborted" in e),
            "started_before_previous_ended": overlapping,
            "duration_s_median": float(np.median(durations)) if durations else None,
            "controllers": dict(Counter(str(m.get("controller", "?")) for m in rec.events("start"))),
        },
        "fixations": len(rec.fixations),
        "face_ids": face_ids,
        "joints_rate_hz": float((len(j) - 1) / (j[-1, 0] - j[0, 0])) if len(j) > 1 and j[-1, 0] > j[0, 0] else None,
        "joints_max_gap_s": float(gaps.max()) if len(gaps) else None,
    }
    extra: dict[str, Any] = {"spans": spans}
    if truth is not None:
        out["truth"], extra["truth"] = _pointing(rec, truth, hfov_deg, size, tol_deg, reaction_s)
    out["_"] = extra
    return out


def _pointing(rec: Record, truth: Truth, hfov_deg: float, size: tuple[int, int], tol_deg: float,
              reaction_s: float) -> tuple[dict, dict]:
    j = rec.joints
    people = match_faces(rec, truth)
    info: dict[str, Any] = {"tol_deg": tol_deg, "reaction_s": reaction_s, "hfov_deg": hfov_deg,
                            "mount": "static (yaw relative to the first measured pose)",
                            "face_to_person": {str(k): v for k, v in sorted(people.items())}}
    if len(j) == 0:
        info["note"] = "no joints in the record: nothing to judge"
        return info, {"people": people, "yaws": {}}
    yaws = speaker_yaws(truth, float(j[0, 1]), size, hfov_deg)
    info["speaker_yaw_deg"] = {str(k): round(v, 2) for k, v in sorted(yaws.items())}
    turns, on_all, n_all, on_late, n_late = [], 0, 0, 0, 0
    for tr in truth.turns:
        if tr.speaker is None:
            continue
        a, b = max(tr.start, float(j[0, 0])), min(tr.end, float(j[-1, 0]))
        row: dict[str, Any] = {"start": tr.start, "end": tr.end, "speaker": tr.speaker,
                               "speaker_yaw_deg": round(yaws[tr.speaker], 2)}
        if b > a:
            ts = np.arange(a, b, 1.0 / GRID_HZ)
            hit = np.abs(np.interp(ts, j[:, 0], j[:, 1]) - yaws[tr.speaker]) <= tol_deg
            late = ts >= tr.start + reaction_s
            row["share_on_speaker"] = float(hit.mean())
            row["share_on_speaker_after_reaction"] = float(hit[late].mean()) if late.any() else None
            on_all, n_all = on_all + int(hit.sum()), n_all + len(hit)
            on_late, n_late = on_late + int(hit[late].sum()), n_late + int(late.sum())
        else:
            row["note"] = "outside the record's joints"
        turns.append(row)
    info["share_on_speaker"] = on_all / n_all if n_all else None
    info["share_on_speaker_after_reaction"] = on_late / n_late if n_late else None
    # fixations chosen on the person who spoke at that moment
    judged, right = 0, 0
    for fx in rec.fixations:
        spk = next((tr.speaker for tr in truth.turns if tr.start <= fx["t"] < tr.end), None)
        if spk is None or fx["face_id"] not in people:
            continue
        judged += 1
        right += people[fx["face_id"]] == spk
    info["fixations_judged"] = judged
    info["fixations_on_speaker_share"] = right / judged if judged else None
    info["speaker_probability"] = _speaker_probability(rec, truth, people)
    info["turns"] = turns
    return info, {"people": people, "yaws": yaws}


def _speaker_probability(rec: Record, truth: Truth, people: dict[int, int],
                         beta: float = paper.SOFTMAX_BETA) -> dict[str, Any]:
    """How decisive the scores were: the softmax(beta * s) probability of the true
    speaker, per scored snapshot whose whole 1 s buffer lies inside one turn; by
    the newest frame's score (the paper's rule) and by the decision score the
    daemon chose by, when the record has it."""
    rows: dict[str, list[float]] = {"newest_frame": [], "decision": []}
    for t, faces in rec.faces:
        spk = next((tr.speaker for tr in truth.turns
                    if tr.start + paper.BUFFER_SECONDS <= t < tr.end), None)
        idx = [i for i, f in enumerate(faces) if people.get(f.id) == spk]
        if spk is None or len(idx) != 1 or len(faces) < 2:
            continue
        for key, vals in (("newest_frame", [f.score for f in faces]),
                          ("decision", [f.decision for f in faces])):
            if all(v is not None for v in vals):
                rows[key].append(float(softmax(vals, beta)[idx[0]]))  # type: ignore[arg-type]
    out: dict[str, Any] = {"beta": beta, "snapshots": len(rows["newest_frame"])}
    for key, ps in rows.items():
        if ps:
            a = np.asarray(ps)
            out[key] = {"mean": round(float(a.mean()), 3), "below_0.8": int((a < 0.8).sum())}
    return out


# ------------------------------------------------------------------ the figure
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 10})
    return plt


def fig_report(path: Path, rec: Record, truth: Truth | None, res: dict, dpi: int = 90) -> None:
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cmap = plt.get_cmap("tab10")
    extra = res["_"]
    tinfo = extra.get("truth") or {"people": {}, "yaws": {}}
    people, yaws = tinfo["people"], tinfo["yaws"]
    face_ids = res["face_ids"]

    def face_color(fid: int):
        if fid in people:
            return cmap(people[fid] % 10)
        return cmap((face_ids.index(fid) + (len(truth.people) if truth else 0)) % 10) if fid in face_ids else "0.4"

    fig, axs = plt.subplots(4, 1, figsize=(13, 10), sharex=True,
                            gridspec_kw={"height_ratios": [3, 2, 2.2, 1.0]})
    ya, pa, sa, ea = axs
    if truth is not None:
        for tr in truth.turns:
            if tr.speaker is None:
                continue
            for ax in (ya, sa):
                ax.axvspan(tr.start, tr.end, color=cmap(tr.speaker % 10), alpha=0.10, lw=0)
            if tr.speaker in yaws:
                y = yaws[tr.speaker]
                tol = res["truth"]["tol_deg"]
                ya.fill_between([tr.start, tr.end], y - tol, y + tol, color=cmap(tr.speaker % 10), alpha=0.18, lw=0)
                ya.plot([tr.start, tr.end], [y, y], color=cmap(tr.speaker % 10), lw=2.5, alpha=0.7)
    j = rec.joints
    if len(j):
        ya.plot(j[:, 0], j[:, 1], color="k", lw=1.4)
        pa.plot(j[:, 0], j[:, 2], color="k", lw=1.4)
        ea.set_xlim(min(0.0, float(j[0, 0])), float(j[-1, 0]) + 0.5)   # the record's span, not the truth's
    has_target_only = has_traj = False
    for a, b, st in extra["spans"]:
        tr = st.get("trajectory")
        if tr:
            has_traj = True
            tt = a + np.arange(len(tr["yaw"])) / tr["fps"]
            ya.plot(tt, tr["yaw"], color="tab:blue", ls="--", lw=1.2)
            pa.plot(tt, tr["pitch"], color="tab:blue", ls="--", lw=1.2)
        elif isinstance(st.get("to"), list) and len(st["to"]) == 2:
            end = b if b is not None else a + 0.5
            ya.plot([a, end], [st["to"][0]] * 2, color="tab:blue", ls=":", lw=1.6)
            pa.plot([a, end], [st["to"][1]] * 2, color="tab:blue", ls=":", lw=1.6)
            has_target_only = True
        ea.broken_barh([(a, (b if b is not None else a + 0.05) - a)], (1.6, 0.8),
                       color="tab:red" if "aborted" in st.get("_end", {}) else "tab:blue", alpha=0.6)
    skips = {round(m["t"], 3) for m in rec.events("skip")}
    for fx in rec.fixations:
        col = face_color(fx["face_id"])
        skipped = round(fx["t"], 3) in skips
        for ax, key in ((ya, "yaw"), (pa, "pitch")):
            ax.scatter([fx["t"]], [fx[key]], s=30, marker="o", facecolors="none" if skipped else col,
                       edgecolors=col, zorder=5)
        ea.scatter([fx["t"]], [1.0], s=18, color=col, marker="|")
    for m in rec.events("skip"):
        ea.scatter([m["t"]], [0.3], s=22, color="tab:red", marker="x")
    # scores
    # the score attention chose by (the record's "decision") solid, the newest frame's faint;
    # a record without "decision" has only the newest frame's, drawn solid
    series: dict[int, list[tuple[float, float]]] = {}
    newest: dict[int, list[tuple[float, float]]] = {}
    for t, faces in rec.faces:
        for f in faces:
            series.setdefault(f.id, []).append((t, f.score if f.decision is None else f.decision))
            if f.decision is not None:
                newest.setdefault(f.id, []).append((t, f.score))
    for fid, pts in sorted(series.items()):
        arr = np.array(pts)
        lab = f"face {fid}" + (f" = person {people[fid]}" if fid in people else "")
        sa.plot(arr[:, 0], arr[:, 1], color=face_color(fid), lw=1.3, marker=".", ms=3, label=lab)
        if fid in newest:
            raw = np.array(newest[fid])
            sa.plot(raw[:, 0], raw[:, 1], color=face_color(fid), lw=0.8, ls=":", alpha=0.6)
    for fx in rec.fixations:
        pts = series.get(fx["face_id"])
        if pts:
            arr = np.array(pts)
            k = int(np.argmin(np.abs(arr[:, 0] - fx["t"])))
            sa.scatter([arr[k, 0]], [arr[k, 1]], s=40, facecolors="none", edgecolors="k", zorder=5)
    sa.axhline(0, color="0.5", lw=0.7)

    ya.set(ylabel="yaw (deg, + = left)", title=_title(res))
    pa.set(ylabel="pitch (deg, + = down)")
    sa.set(ylabel="speaking score" + ("\n(dotted: newest frame)" if newest else ""))
    ea.set(ylim=(0, 2.6), yticks=[0.3, 1.0, 2.0], yticklabels=["skip", "fixation", "move"], xlabel="t (s)")
    handles = [Line2D([], [], color="k", lw=1.4, label="measured (encoders)")]
    if has_traj:
        handles.append(Line2D([], [], color="tab:blue", ls="--", label="commanded trajectory"))
    if has_target_only:
        handles.append(Line2D([], [], color="tab:blue", ls=":", lw=1.6, label="commanded target (setAngles)"))
    handles.append(Line2D([], [], color="0.3", marker="o", ls="", label="fixation target (hollow: skipped)"))
    if truth is not None:
        handles.append(Patch(color="0.5", alpha=0.3, label=f"speaker turn: the speaker's yaw +-{res['truth']['tol_deg']:g} deg"))
    ya.legend(handles=handles, fontsize=8, loc="best", framealpha=0.85)
    if series:
        sa.legend(fontsize=8, loc="upper right", ncol=min(4, len(series)),
                  title="circles: the chosen face", title_fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi)
    plt.close(fig)


def _title(res: dict) -> str:
    m = res["moves"]
    s = f"{Path(res['record']).name}: {m['started']} moves, {m['skipped']} skipped fixations"
    tr = res.get("truth")
    if tr and tr.get("share_on_speaker") is not None:
        s += (f"; head on the speaker (+-{tr['tol_deg']:g} deg) {100 * tr['share_on_speaker']:.0f} % of speaking "
              f"time, {100 * (tr['share_on_speaker_after_reaction'] or 0):.0f} % after {tr['reaction_s']:g} s")
    return s


# ------------------------------------------------------------------ the command's core


def run(record: str | os.PathLike, out_dir: str | os.PathLike, *, truth: str | os.PathLike | None = None,
        skip_bad: bool = False, hfov_deg: float = paper.CAMERA_HFOV_DEG, size: tuple[int, int] = (640, 480),
        tol_deg: float = POINT_TOL_DEG, reaction_s: float = REACTION_S, figures: bool = True) -> dict:
    """Read (everything first, so a bad file writes nothing), analyse, write
    `summary.json` and `report.png` into `out_dir`; returns the summary."""
    rec = read_record(record, skip_bad=skip_bad)
    tr = read_truth(truth) if truth is not None else None
    res = analyse(rec, tr, hfov_deg=hfov_deg, size=size, tol_deg=tol_deg, reaction_s=reaction_s)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res["figures"] = []
    if figures:
        fig_report(out / "report.png", rec, tr, res)
        res["figures"].append("report.png")
    if truth is not None:
        res["truth_file"] = str(truth)
    res.pop("_")
    clean = json_safe(res, 4)
    (out / "summary.json").write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")
    return clean
