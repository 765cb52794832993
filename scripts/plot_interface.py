#!/usr/bin/python3
"""Plot the wall-normal displacement of the fluid-wall interface versus x.

Reads an ifsi "observation file" (HDF5) with datasets at the root:
  points        (Np, d)      reference coordinates of interface points
  times         (Nt,)        observation times
  displacement  (Nt, Np, d)  wall displacement at the points
  normals       (Np, d)      optional, unit normals outward from the fluid
  mask          (Nt, Np)     optional int8; 1 = observed, 0 = missing (dropped)
                             (the observation format of docs/usage.md)
  sigma         (Nt, Np)     optional, ignored here

The wall-normal displacement is u.n if normals exist, otherwise the last
displacement component (u_y in 2D, u_z in 3D).  Points are split into groups
by the sign of the normal's last component (upper/lower wall of a 2D channel;
without normals: by the sign of the last coordinate minus its mean), each
group is drawn as one curve sorted by x, one panel per requested time (like
Fig. 5.2 of Perego, Veneziani, Vergara, SIAM J. Sci. Comput. 2011).

Usage:
  plot_interface.py obs.h5 [-o obs.png] [--times 0.001,0.004,0.007,0.010]
                    [--compare fit.h5 --labels data,fit] [--summary] [--no-plot]

--summary prints, for every time in the file (or for the --times selection with
--summary-selected), max |u.n| over unmasked points and the x where it occurs.
Exit status: 0 ok, 1 bad input, 2 missing python packages.
"""
import argparse
import math
import os
import signal
import sys
import tempfile

try:
    import numpy as np
    import h5py
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError as exc:  # pragma: no cover
    print("plot_interface.py: cannot import %s; run it with /usr/bin/python3 "
          "(which has numpy, h5py, matplotlib)" % exc.name, file=sys.stderr)
    sys.exit(2)

DEFAULT_TIMES = "0.001,0.004,0.007,0.010"
NORMAL_TOL = 1e-8


class InputError(Exception):
    pass


class Observation:
    """Contents of one observation file, validated."""

    def __init__(self, path):
        self.path = path
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise InputError("%s: cannot open as HDF5 (%s)" % (path, exc))
        with f:
            for name in ("points", "times", "displacement"):
                if name not in f:
                    raise InputError("%s: missing dataset '%s' (has: %s)"
                                     % (path, name, ", ".join(sorted(f.keys()))))
            self.points = np.asarray(f["points"][...], dtype=float)
            self.times = np.asarray(f["times"][...], dtype=float).reshape(-1)
            self.disp = np.asarray(f["displacement"][...], dtype=float)
            self.normals = (np.asarray(f["normals"][...], dtype=float)
                            if "normals" in f else None)
            mask = np.asarray(f["mask"][...]) if "mask" in f else None

        if self.points.ndim != 2 or self.points.shape[1] not in (1, 2, 3):
            raise InputError("%s: points must be (Np, d) with d in 1..3, got %s"
                             % (path, self.points.shape))
        npts, dim = self.points.shape
        nt = self.times.size
        self.dim = dim
        if nt == 0 or npts == 0:
            raise InputError("%s: empty data (Nt=%d, Np=%d)" % (path, nt, npts))
        if self.disp.shape != (nt, npts, dim):
            raise InputError("%s: displacement has shape %s, expected (Nt, Np, d)"
                             " = %s" % (path, self.disp.shape, (nt, npts, dim)))
        if self.normals is not None and self.normals.shape != (npts, dim):
            raise InputError("%s: normals has shape %s, expected %s"
                             % (path, self.normals.shape, (npts, dim)))
        if mask is not None:
            if mask.shape != (nt, npts):
                raise InputError("%s: mask has shape %s, expected %s"
                                 % (path, mask.shape, (nt, npts)))
            self.valid = mask != 0
        else:
            self.valid = np.ones((nt, npts), dtype=bool)

        # wall-normal displacement (Nt, Np)
        if self.normals is not None:
            self.un = np.einsum("tpd,pd->tp", self.disp, self.normals)
            self.un_label = r"$\mathbf{u}\cdot\mathbf{n}$"
        else:
            self.un = self.disp[:, :, -1]
            self.un_label = r"$u_%s$" % "xyz"[dim - 1]
        self.valid &= np.isfinite(self.un)

        # groups: list of (label, index array sorted by x)
        comp = "xyz"[dim - 1]
        if self.normals is not None:
            key = self.normals[:, -1]
            names = (r"upper wall ($n_%s>0$)" % comp,
                     r"lower wall ($n_%s<0$)" % comp,
                     r"$n_%s\approx 0$" % comp)
        else:
            key = self.points[:, -1] - self.points[:, -1].mean()
            names = (r"upper wall ($%s>\bar %s$)" % (comp, comp),
                     r"lower wall ($%s<\bar %s$)" % (comp, comp),
                     r"$%s=\bar %s$" % (comp, comp))
        tol = NORMAL_TOL * max(1.0, float(np.abs(key).max()))
        sel = [key > tol, key < -tol, np.abs(key) <= tol]
        if self.normals is not None:
            # a wall whose normal points towards the mid-plane is an inner wall (e.g. the apex
            # side of a bifurcation's branches): split it off so each curve is one wall
            side = self.points[:, -1] - 0.5 * (self.points[:, -1].max() + self.points[:, -1].min())
            inner_up, inner_lo = sel[1] & (side > tol), sel[0] & (side < -tol)
            if inner_up.any() or inner_lo.any():
                sel = [sel[0] & ~inner_lo, sel[1] & ~inner_up, sel[2], inner_up, inner_lo]
                names = names + (r"inner wall, upper branch", r"inner wall, lower branch")
        x = self.points[:, 0]
        self.groups = []
        for name, s in zip(names, sel):
            idx = np.nonzero(s)[0]
            if idx.size:
                self.groups.append((name, idx[np.argsort(x[idx], kind="stable")]))

    def nearest(self, t):
        """Index of the stored time nearest to t."""
        return int(np.argmin(np.abs(self.times - t)))

    def summary_row(self, k):
        ok = self.valid[k]
        if not ok.any():
            return float("nan"), float("nan")
        a = np.where(ok, np.abs(self.un[k]), -np.inf)
        i = int(np.argmax(a))
        return float(a[i]), float(self.points[i, 0])


def parse_times(text):
    try:
        vals = [float(s) for s in text.replace(";", ",").split(",") if s.strip()]
    except ValueError:
        raise InputError("--times: expected comma-separated numbers, got '%s'"
                         % text)
    if not vals:
        raise InputError("--times: no times given")
    return vals


def fmt_t(t):
    return "%.4g" % t


TIME_UNIT = "s"


def panel_title(obs, t_req, k):
    t = obs.times[k]
    title = "t = %s %s" % (fmt_t(t), TIME_UNIT)
    span = obs.times.max() - obs.times.min()
    scale = max(abs(t_req), span, 1e-300)
    if t_req < obs.times.min() - 1e-9 * scale or t_req > obs.times.max() + 1e-9 * scale:
        title += "\n(requested %s %s: outside data [%s, %s])" % (
            fmt_t(t_req), TIME_UNIT, fmt_t(obs.times.min()),
            fmt_t(obs.times.max()))
    elif abs(t - t_req) > 1e-6 * scale:
        title += " (nearest to requested %s)" % fmt_t(t_req)
    return title


def plot(obs, cmp, times_req, labels, out, args):
    n = len(times_req)
    ncols = 1 if n == 1 else (2 if n <= 4 else int(math.ceil(math.sqrt(n))))
    nrows = int(math.ceil(n / ncols))
    plt.rcParams.update({
        "font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9,
        "legend.fontsize": 8, "xtick.labelsize": 8, "ytick.labelsize": 8,
        "axes.spines.top": False, "axes.spines.right": False,
        "grid.alpha": 0.35, "grid.linewidth": 0.5,
    })
    fig, axes = plt.subplots(nrows, ncols, sharex=True, sharey=True,
                             figsize=(3.6 * ncols + 0.4, 2.5 * nrows + 0.5),
                             squeeze=False, constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    style = args.style
    if style == "auto":
        style = "markers" if obs.dim == 3 else "line"
    global TIME_UNIT
    lu, TIME_UNIT = args.length_unit, args.time_unit
    for j, t_req in enumerate(times_req):
        ax = axes[j // ncols][j % ncols]
        k = obs.nearest(t_req)
        x = obs.points[:, 0]
        for g, (gname, idx) in enumerate(obs.groups):
            ok = obs.valid[k, idx]
            ii = idx[ok]
            lab = gname if cmp is None else "%s, %s" % (labels[0], gname)
            c = colors[g % len(colors)]
            if style == "line":
                # break the line where points are masked (NaN gaps)
                y = np.where(ok, obs.un[k, idx], np.nan)
                ax.plot(x[idx], y, "-", color=c, lw=1.4, label=lab)
            else:
                ax.plot(x[ii], obs.un[k, ii], ".", color=c, ms=3, label=lab)
        title = panel_title(obs, t_req, k)
        if cmp is not None:
            kc = cmp.nearest(obs.times[k])
            xc = cmp.points[:, 0]
            for g, (gname, idx) in enumerate(cmp.groups):
                ii = idx[cmp.valid[kc, idx]]
                c = colors[g % len(colors)]
                ax.plot(xc[ii], cmp.un[kc, ii], "o", mfc="none", mec=c, mew=0.9,
                        ms=3.5, label="%s, %s" % (labels[1], gname))
            tc = cmp.times[kc]
            if abs(tc - obs.times[k]) > 1e-6 * max(abs(tc), 1e-300):
                title += "\n(%s at t = %s %s)" % (labels[1], fmt_t(tc), TIME_UNIT)
        ax.set_title(title)
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
        ax.grid(True)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4),
                            useMathText=True)
    for j in range(n, nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    for r in range(nrows):
        axes[r][0].set_ylabel("%s [%s]" % (obs.un_label, lu))
    for c in range(min(ncols, n)):
        # bottom-most visible axis in each column gets the x label
        rb = max(r for r in range(nrows) if r * ncols + c < n)
        axes[rb][c].set_xlabel("x [%s]" % lu)
        axes[rb][c].xaxis.set_tick_params(labelbottom=True)
    axes[0][0].legend(loc="best", frameon=False)
    if args.title:
        fig.suptitle(args.title)

    out = os.path.abspath(out)
    d = os.path.dirname(out)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(out) + ".",
                               suffix=".tmp", dir=d)
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=args.dpi)
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    print("wrote %s" % out)


def print_summary(obs, indices, label):
    print("# %s: %d points, %d times, normal displacement = %s"
          % (label, obs.points.shape[0], obs.times.size,
             "u.n" if obs.normals is not None else "u_%s" % "xyz"[obs.dim - 1]))
    print("# %14s %14s %14s %8s" % ("t", "max|u_n|", "x_at_max", "n_valid"))
    for k in indices:
        m, xm = obs.summary_row(k)
        print("%16.8g %14.6e %14.6g %8d" % (obs.times[k], m, xm,
                                            int(obs.valid[k].sum())))


def main(argv=None):
    ap = argparse.ArgumentParser(
        description="Plot wall-normal interface displacement vs x at several "
                    "times from an ifsi observation file (HDF5).")
    ap.add_argument("file", help="observation file (.h5)")
    ap.add_argument("-o", "--output", help="output PNG (default: FILE with .png)")
    ap.add_argument("--times", default=DEFAULT_TIMES,
                    help="comma-separated times, one panel each; nearest stored "
                         "time is used (default %s)" % DEFAULT_TIMES)
    ap.add_argument("--compare", metavar="OTHER.h5",
                    help="second observation file overlaid as markers")
    ap.add_argument("--labels", default="data,compare",
                    help="labels of FILE and --compare, comma-separated "
                         "(default data,compare)")
    ap.add_argument("--summary", action="store_true",
                    help="print max |u_n| and its x-location per time")
    ap.add_argument("--summary-selected", action="store_true",
                    help="with --summary, only the --times selection")
    ap.add_argument("--no-plot", action="store_true", help="do not write a PNG")
    ap.add_argument("--style", choices=("auto", "line", "markers"), default="auto",
                    help="curves or markers for FILE (auto: line in 2D, markers "
                         "in 3D)")
    ap.add_argument("--length-unit", default="cm")
    ap.add_argument("--time-unit", default="s")
    ap.add_argument("--title", help="figure title")
    ap.add_argument("--dpi", type=int, default=200)
    args = ap.parse_args(argv)

    try:
        times_req = parse_times(args.times)
        labels = [s.strip() for s in args.labels.split(",")]
        if len(labels) != 2 or not all(labels):
            raise InputError("--labels: expected two comma-separated labels, "
                             "got '%s'" % args.labels)
        obs = Observation(args.file)
        cmp = Observation(args.compare) if args.compare else None
        if args.summary:
            if args.summary_selected:
                idx = [obs.nearest(t) for t in times_req]
                for t, k in zip(times_req, idx):
                    if "outside" in panel_title(obs, t, k):
                        print("# note: requested t=%s outside data [%s, %s], "
                              "using t=%s" % (fmt_t(t), fmt_t(obs.times.min()),
                                              fmt_t(obs.times.max()),
                                              fmt_t(obs.times[k])))
            else:
                idx = range(obs.times.size)
            print_summary(obs, idx, labels[0] if cmp else args.file)
            if cmp is not None:
                idx = ([cmp.nearest(t) for t in times_req] if args.summary_selected
                       else range(cmp.times.size))
                print_summary(cmp, idx, labels[1])
        if not args.no_plot:
            out = args.output or os.path.splitext(args.file)[0] + ".png"
            plot(obs, cmp, times_req, labels, out, args)
    except InputError as exc:
        print("plot_interface.py: error: %s" % exc, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    if hasattr(signal, "SIGPIPE"):  # quiet exit when piped into head etc.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    sys.exit(main())
