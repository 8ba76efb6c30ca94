#!/usr/bin/python3
"""Draws the pictures of a voxsphere comparison and writes its HTML page.

Called by `voxsphere compare STORE... --out-dir DIR` (and by `voxsphere report` with several
stores), which writes DIR/compare.json (per store the statistics, the paired wins and losses
against the baseline and every done object's values, under the names of `inspect --json`)
before running this script:

    /usr/bin/python3 scripts/compare.py DIR/compare.json

Writes DIR/box_<metric>.png (a box plot per metric, a box per store),
DIR/scatter_area_distortion_rms.png (D_A against the degree-20 RMS in voxels, or the highest
degree present, one colour per store), DIR/pictures.json (the pictures' files, titles and sizes)
and DIR/index.html (the table and the pictures). Needs Debian's python3-matplotlib.
"""
import html
import json
import math
import os
import pathlib
import re
import sys

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError as e:  # pragma: no cover
    print(f"compare.py: {e}; install Debian's python3-matplotlib (apt-get install "
          "python3-matplotlib) and run with /usr/bin/python3", file=sys.stderr)
    sys.exit(4)

DPI = 100
SIZE_BOX = (8.0, 4.0)
SIZE_SCATTER = (8.0, 6.0)
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]
LABELS = {"flips": "flips", "area_distortion": "D_A (area distortion)",
          "length_distortion": "D_L (length distortion)", "stretch_l2": "L2 stretch",
          "seconds": "seconds",
          "optimize_iterations": "optimizer iterations"}


def label(metric):
    m = re.fullmatch(r"reconstruction_rms_voxels_L(\d+)", metric)
    if m:
        return f"fit RMS at degree {m.group(1)} (voxels)"
    m = re.fullmatch(r"heldback_rms_voxels_L(\d+)", metric)
    if m:
        return f"held-back RMS at degree {m.group(1)} (voxels)"
    return LABELS.get(metric, metric)


def file_safe(name):
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def pixels(size):
    return [int(round(size[0] * DPI)), int(round(size[1] * DPI))]


def wide_range(values):
    """True if positive values span more than two decades (then the axis is logarithmic)."""
    pos = [v for v in values if v > 0]
    return len(pos) == len(values) and pos and max(pos) / min(pos) > 100


def box_plot(comparison, metric, path):
    stores = comparison["stores"]
    data = [list(s["values"].get(metric, {}).values()) for s in stores]
    fig, ax = plt.subplots(figsize=SIZE_BOX)
    names = [s["name"] for s in stores]
    shown = [d if d else [math.nan] for d in data]
    ax.boxplot(shown, labels=names, showfliers=True)
    for i, d in enumerate(data):  # every object as a dot beside its box
        ax.plot([i + 1.25] * len(d), d, ".", color="0.4", markersize=3)
    flat = [v for d in data for v in d]
    if flat and wide_range(flat):
        ax.set_yscale("log")
    better = comparison["better"].get(metric, "lower")
    ax.set_title(f"{label(metric)} ({better} is better; baseline {comparison['baseline']})")
    ax.set_ylabel(label(metric))
    plt.setp(ax.get_xticklabels(), rotation=20, ha="right")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def rms_metric(comparison):
    """The RMS metric of the scatter: degree 20 if present, else the highest degree."""
    degrees = set()
    for s in comparison["stores"]:
        for m in s["values"]:
            r = re.fullmatch(r"reconstruction_rms_voxels_L(\d+)", m)
            if r and s["values"][m]:
                degrees.add(int(r.group(1)))
    if not degrees:
        return None
    return "reconstruction_rms_voxels_L" + str(20 if 20 in degrees else max(degrees))


def scatter(comparison, y_metric, path):
    fig, ax = plt.subplots(figsize=SIZE_SCATTER)
    xs_all, ys_all = [], []
    for k, s in enumerate(comparison["stores"]):
        x, y = s["values"].get("area_distortion", {}), s["values"].get(y_metric, {})
        ids = sorted(set(x) & set(y))
        xs, ys = [x[i] for i in ids], [y[i] for i in ids]
        xs_all += xs
        ys_all += ys
        # Markers and sizes differ by store, so that equal values of two stores both show.
        ax.scatter(xs, ys, s=max(8, 60 - 10 * k), color=f"C{k % 10}",
                   marker=MARKERS[k % len(MARKERS)], label=f"{s['name']} ({len(ids)})",
                   alpha=0.75)
    if xs_all and wide_range(xs_all):
        ax.set_xscale("log")
    if ys_all and wide_range(ys_all):
        ax.set_yscale("log")
    ax.set_xlabel(label("area_distortion"))
    ax.set_ylabel(label(y_metric))
    ax.set_title("area distortion against the fit error, one colour per store")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def draw(comparison, out_dir, prefix=""):
    """Draws the pictures into out_dir; returns [{file, title, size}] (file relative to
    out_dir's parent when prefix is that folder's name + "/", else to out_dir)."""
    pics = []
    for metric in comparison["metrics"]:
        if not any(s["values"].get(metric) for s in comparison["stores"]):
            continue
        name = f"box_{file_safe(metric)}.png"
        box_plot(comparison, metric, os.path.join(out_dir, name))
        pics.append({"file": prefix + name, "title": label(metric), "size": pixels(SIZE_BOX)})
    y = rms_metric(comparison)
    if y and any(s["values"].get("area_distortion") for s in comparison["stores"]):
        name = "scatter_area_distortion_rms.png"
        scatter(comparison, y, os.path.join(out_dir, name))
        pics.append({"file": prefix + name, "title": f"{label('area_distortion')} against "
                     f"{label(y)}", "size": pixels(SIZE_SCATTER)})
    return pics


def fmt(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def table_html(comparison):
    """The comparison's table (as `voxsphere compare` prints it) as HTML."""
    e = html.escape
    h = ["<table><thead><tr><th>store</th><th>objects</th><th>done</th><th>failed</th>"
         "<th>newly failed</th><th>newly done</th></tr></thead><tbody>"]
    for s in comparison["stores"]:
        base = " (baseline)" if s["name"] == comparison["baseline"] else ""
        h.append(f"<tr><td class=\"t\">{e(s['name'])}{base}</td><td>{s['objects']}</td>"
                 f"<td>{s['done']}</td><td>{s['failed']}</td><td>{s['newly_failed']}</td>"
                 f"<td>{s['newly_done']}</td></tr>")
    h.append("</tbody></table>")
    h.append("<table><thead><tr><th>metric</th><th>store</th><th>n</th><th>median</th>"
             "<th>p90</th><th>max</th><th>wins</th><th>losses</th><th>ties</th>"
             "<th>most changed</th></tr></thead><tbody>")
    for m in comparison["metrics"]:
        for s in comparison["stores"]:
            st = s["stats"][m]
            p = s["paired"].get(m)
            cells = [f"<td class=\"t\">{e(label(m))}</td>", f"<td class=\"t\">{e(s['name'])}</td>",
                     f"<td>{st['count']}</td>", f"<td>{fmt(st['median'])}</td>",
                     f"<td>{fmt(st['p90'])}</td>", f"<td>{fmt(st['max'])}</td>"]
            if p:
                changed = ", ".join(f"{c['id']} {fmt(c['baseline'])} → {fmt(c['value'])}"
                                    for c in p["most_changed"][:3])
                cells += [f"<td>{p['wins']}</td>", f"<td>{p['losses']}</td>",
                          f"<td>{p['ties']}</td>", f"<td class=\"t\">{e(changed)}</td>"]
            else:
                cells += ["<td></td>"] * 4
            h.append("<tr>" + "".join(cells) + "</tr>")
    h.append("</tbody></table>")
    return "\n".join(h)


def pictures_html(pics):
    e = html.escape
    h = []
    for p in pics:
        w, hh = p["size"]
        h.append(f"<h3>{e(p['title'])}</h3><img src=\"{e(p['file'])}\" width=\"{w}\" "
                 f"height=\"{hh}\" alt=\"{e(p['title'])}\">")
    return "\n".join(h)


CSS = ("body{font-family:sans-serif;margin:1em 2em}table{border-collapse:collapse;margin:1em 0}"
       "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}td.t{text-align:left}")


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: compare.py DIR/compare.json")
    comparison = json.loads(pathlib.Path(sys.argv[1]).read_text(encoding="utf-8"))
    out_dir = os.path.dirname(os.path.abspath(sys.argv[1]))
    pics = draw(comparison, out_dir)
    with open(os.path.join(out_dir, "pictures.json"), "w", encoding="utf-8") as fh:
        json.dump(pics, fh, indent=1)
    page = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
            f"<title>voxsphere comparison</title><style>{CSS}</style></head><body>",
            f"<h1>voxsphere comparison (baseline {html.escape(comparison['baseline'])})</h1>",
            table_html(comparison), pictures_html(pics), "</body></html>"]
    with open(os.path.join(out_dir, "index.html"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(page) + "\n")


if __name__ == "__main__":
    main()
