#!/usr/bin/env python3
"""Prototype of issue 9's image-space channel (item 5), to decide whether to build it.

The channel tests the mask's compressed coefficients z_t = U_h^T X_t U_w (the
tensor regression's Tucker bases, 95 % energy) against a phase-indexed model
built like vistr_gp::PhaseIndexed (per-phase mean, spread pooled over p +- 5,
the slope term with sigma_phi = 2 frames, a floor at a tenth of the RMS
spread; diagonal, no correlation), along the phase vistr's default detector
tracked from vision. Thresholds: the empirical 0.995 quantile of
leave-one-run-out statistics on the fit runs. Prints the holdout false-alarm
rate and the alarm frequency on the replays' false-data frames.

Usage (numpy and Pillow; about 5 minutes on 2 cores for the paper preset):

    vistr fit --data D --out m.vmodel
    vistr detect --model m.vmodel --data D --out eval.csv
    vistr detect --model m.vmodel --data D --run nominal-00 ... --run nominal-09 --out fit.csv
    python3 docs/experiments/image_channel.py D fit.csv eval.csv
"""
import collections
import csv
import json
import os
import sys

import numpy as np
from PIL import Image


def phases(path):
    out = collections.defaultdict(list)
    for row in csv.DictReader(open(path)):
        out[row["run"]].append(int(row["phase"]))
    return {k: np.array(v) for k, v in out.items()}


def masks(root, run):
    folder = os.path.join(root, "runs", run, "masks")
    return np.stack([np.array(Image.open(os.path.join(folder, f))) > 0 for f in sorted(os.listdir(folder))]).astype(np.float32)


def basis(gram, share=0.95):
    w, v = np.linalg.eigh(gram)
    w, v = w[::-1], v[:, ::-1]
    return v[:, : int(np.searchsorted(np.cumsum(w) / w.sum(), share) + 1)]


def model(z, ph, runs, phases_total, w=5, phase_sd=2.0, floor_fraction=0.1):
    k = z[runs[0]].shape[1]
    s, s2, n = np.zeros((phases_total, k)), np.zeros((phases_total, k)), np.zeros(phases_total)
    firsts = []
    for r in runs:
        first = {}
        for t, p in enumerate(ph[r]):
            first.setdefault(p, t)
        firsts.append(first)
        for p, t in first.items():
            s[p] += z[r][t]
            n[p] += 1
    m = s / np.maximum(n, 1)[:, None]
    for r, first in zip(runs, firsts):
        for p, t in first.items():
            s2[p] += (z[r][t] - m[p]) ** 2
    box = np.ones(2 * w + 1)
    v = np.array([np.convolve(s2[:, c], box, "same") for c in range(k)]).T
    v /= np.maximum(np.convolve(np.maximum(n - 1, 0), box, "same"), 1)[:, None]
    smooth = np.array([np.convolve(m[:, c], np.ones(5) / 5, "same") for c in range(k)]).T
    v += (np.gradient(smooth, axis=0) * phase_sd) ** 2
    v = np.maximum(v, (floor_fraction * np.sqrt(v.mean())) ** 2)
    return m, np.sqrt(v * (1 + 1 / np.maximum(n, 1))[:, None])


def cusum(u, k):
    s, out, limit = np.zeros(u.shape[1]), np.empty(len(u)), 2 * np.sqrt(u.shape[1])
    for t, x in enumerate(u):
        length = np.linalg.norm(x)
        if length > limit:
            x = x * limit / length
        v = s + x
        c = np.linalg.norm(v)
        s = np.zeros_like(s) if c <= k else v * (1 - k / c)
        out[t] = s @ s
    return out


def main(root, fit_csv, eval_csv):
    manifest = json.load(open(os.path.join(root, "dataset.json")))
    onsets = {r["id"]: r["attack"]["onset_frame"] for r in manifest["runs"] if "attack" in r}
    ph = phases(fit_csv)
    ph.update(phases(eval_csv))
    fit = sorted(r for r in ph if r.startswith("nominal"))
    raw = {r: masks(root, r) for r in fit}
    u_h = basis(sum(np.einsum("thw,tgw->hg", m, m, optimize=True) for m in raw.values()))
    u_w = basis(sum(np.einsum("thw,thv->wv", m, m, optimize=True) for m in raw.values()))
    print(f"P = {u_h.shape[1]}, Q = {u_w.shape[1]}")
    project = lambda m: np.einsum("hp,thw,wq->tpq", u_h, m, u_w, optimize=True).reshape(len(m), -1)
    z = {r: project(m) for r, m in raw.items()}
    del raw
    for r in ph:
        if r not in z:
            z[r] = project(masks(root, r))
    total = max(p.max() for p in ph.values()) + 1
    standardized = lambda r, m, sd: (z[r] - m[np.minimum(ph[r], total - 1)]) / sd[np.minimum(ph[r], total - 1)]
    k = z[fit[0]].shape[1]
    tests = [("per frame", lambda u: (u * u).sum(1))]
    tests += [(f"CUSUM k {c:.1f}", (lambda c: lambda u: cusum(u, c))(c)) for c in (0.5 * np.sqrt(k), np.sqrt(k))]
    m, sd = model(z, ph, fit, total)

    def deviation(r):
        run = os.path.join(root, "runs", r)
        truth = np.loadtxt(os.path.join(run, "truth.csv"), delimiter=",", skiprows=1)[:, 2:]
        reported = np.loadtxt(os.path.join(run, "encoder.csv"), delimiter=",", skiprows=1)[:, 2:]
        return np.abs(truth - reported).max(1)

    # False data: more than the largest deviation on any clean frame (as vistr-eval's metrics).
    limit = max(deviation(r)[: onsets[r]].max() for r in onsets)
    for name, test in tests:
        calibration = []
        for r in fit:
            lm, lsd = model(z, ph, [x for x in fit if x != r], total)
            calibration.append(standardized(r, lm, lsd))
        threshold = np.quantile(test(np.concatenate(calibration)), 0.995)
        holdout = [r for r in ph if r.startswith("holdout")]
        far = np.mean(np.concatenate([test(standardized(r, m, sd)) > threshold for r in holdout]))
        line = [f"{name}: threshold {threshold:.1f}, holdout false-alarm rate {far:.4f}"]
        for severity in ("0.2cm", "0.5cm", "1cm", "5cm"):
            hits = []
            for r in sorted(x for x in ph if x.startswith(f"replay-{severity}-")):
                false_data = deviation(r) > limit
                false_data[: onsets[r]] = False
                hits.append((test(standardized(r, m, sd)) > threshold)[false_data].mean())
            line.append(f"{severity} {np.mean(hits):.3f}")
        print(", ".join(line), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
