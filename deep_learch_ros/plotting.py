"""Pictures of cost maps and paths (matplotlib, no display needed)."""

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def draw_grid(ax, grid: np.ndarray, title: str, cmap: str = 'viridis', vmin=None, vmax=None):
    """
    Draw ``grid`` [H, W] in grid coordinates (x right, y up: row 0 at the bottom).

    ``inf`` cells are drawn black. Returns the image for a colour bar.
    """
    shown = np.ma.masked_invalid(np.where(np.isinf(grid), np.nan, grid))
    colours = plt.get_cmap(cmap).copy()
    colours.set_bad('black')
    h, w = grid.shape
    image = ax.imshow(shown, origin='lower', extent=(0, w, 0, h), cmap=colours,
                      vmin=vmin, vmax=vmax, interpolation='nearest')
    ax.set_title(title)
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    return image


def draw_path(ax, path: np.ndarray, colour: str = 'white', label: str = None):
    """Draw the polyline ``path`` [n, 2] of (x, y) with its start and goal marked."""
    path = np.asarray(path)
    ax.plot(path[:, 0], path[:, 1], '-', color=colour, lw=1.6, label=label)
    ax.plot(path[0, 0], path[0, 1], 'o', color=colour, ms=5)
    ax.plot(path[-1, 0], path[-1, 1], '*', color=colour, ms=9)


def save_cost_and_path(cost: np.ndarray, path: np.ndarray, out: str, title: str = 'cost'):
    """Write a PNG of ``cost`` [H, W] with ``path`` [n, 2] drawn over it."""
    fig, ax = plt.subplots(figsize=(5.5, 5))
    image = draw_grid(ax, cost, title)
    draw_path(ax, path)
    fig.colorbar(image, ax=ax, label='cost per cell length')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def draw_occupancy(ax, occupancy: np.ndarray, title: str = 'occupancy'):
    """Draw an occupancy grid [H, W]: free white, occupied black, unknown grey, heading red."""
    from matplotlib.colors import ListedColormap
    from .worlds.occupancy import FREE, HEADING, OCCUPIED, UNKNOWN
    codes = np.select([occupancy == UNKNOWN, occupancy == FREE, occupancy == HEADING,
                       occupancy == OCCUPIED], [0, 1, 2, 3], 1)
    h, w = occupancy.shape
    ax.imshow(codes, origin='lower', extent=(0, w, 0, h), interpolation='nearest',
              cmap=ListedColormap(['#9a9a9a', 'white', '#d62728', 'black']), vmin=0, vmax=3)
    ax.set_title(title)


def save_scene(dataset, scene: int, out: str):
    """Write a PNG of one data set scene: occupancy, true cost, and its demonstrations."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    occupancy = dataset.occupancy[scene]
    draw_occupancy(axes[0], occupancy, f'occupancy ({dataset.kind})')
    if dataset.kind == 'lidar':
        x, y, _ = dataset.scene_meta[scene]
        axes[0].plot(x, y, 'o', color='tab:blue', ms=6, label='lidar')
        axes[0].legend(loc='upper right', fontsize=8)
    cost = dataset.true_cost[scene].astype(float)
    image = draw_grid(axes[1], cost, 'true cost (black: obstacle)')
    fig.colorbar(image, ax=axes[1], fraction=0.046)
    draw_grid(axes[2], cost, f'{len(dataset.demos_of(scene))} demonstrations')
    colours = plt.get_cmap('tab20')
    for k, d in enumerate(dataset.demos_of(scene)):
        draw_path(axes[2], dataset.demo(d), colour=colours(k % 20))
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def _finish_curves(fig, ax, x_label: str, y_label: str, out: str) -> None:
    """Label, grid and legend a curves figure, write it to ``out`` and close it."""
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def save_learning_curves(runs: dict, x_key: str, x_label: str, out: str,
                         y_key: str = 'val_loss', y_label: str = 'validation LEARCH loss'):
    """
    Write a PNG of ``y_key`` against ``x_key``, one curve per run.

    ``runs`` maps a run's name to (config, history rows).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name, (config, history) in runs.items():
        if not history:
            continue
        xs = [row[x_key] for row in history]
        ys = [row[y_key] for row in history]
        label = 'single-step baseline (K=1)' if name == 'single_step' else \
            f'CNN training steps: {config.inner_steps:,}'
        ax.plot(xs, ys, '--' if name == 'single_step' else '-', marker='.', label=label)
    _finish_curves(fig, ax, x_label, y_label, out)


def save_curve_bands(curves: dict, out: str, x_label: str = 'LEARCH iterations',
                     y_label: str = 'validation LEARCH loss'):
    """
    Write a PNG of one mean curve per run with the band of its seeds (min to max).

    ``curves`` maps a run's name to a list (one per seed) of (xs, ys) of equal length.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name, seeds in curves.items():
        xs = np.asarray(seeds[0][0], dtype=float)
        ys = np.array([np.asarray(y, dtype=float) for _, y in seeds])
        line, = ax.plot(xs, ys.mean(axis=0), '--' if name == 'single_step' else '-',
                        label=f'{name} ({len(seeds)} seeds)')
        ax.fill_between(xs, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.2)
    _finish_curves(fig, ax, x_label, y_label, out)


def save_cost_comparison(occupancy, true_cost, learned, out: str, demos=None, plans=None):
    """
    Write a PNG of N scenes as rows: occupancy, true cost, learned cost [N, H, W].

    ``demos`` and ``plans``, if given, are per-scene lists of paths drawn on the
    true cost (demonstrations, white) and on the learned cost (planned, red).
    """
    n = len(occupancy)
    fig, axes = plt.subplots(n, 3, figsize=(11, 3.4 * n), squeeze=False)
    for k in range(n):
        draw_occupancy(axes[k, 0], occupancy[k])
        image = draw_grid(axes[k, 1], true_cost[k].astype(float), 'true cost')
        fig.colorbar(image, ax=axes[k, 1], fraction=0.046)
        image = draw_grid(axes[k, 2], learned[k], 'learned cost')
        fig.colorbar(image, ax=axes[k, 2], fraction=0.046)
        for path in (demos[k] if demos is not None else []):
            draw_path(axes[k, 1], path, 'white')
            draw_path(axes[k, 2], path, 'white')
        for path in (plans[k] if plans is not None else []):
            draw_path(axes[k, 2], path, 'tab:red')
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
