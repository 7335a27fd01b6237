"""Evaluation reports: the terminal table, Markdown / CSV tables and PNG plots (matplotlib, Agg).

matplotlib is imported only by the plotting functions, so the tables work without it.
"""

from __future__ import annotations

import csv
import json
import os
import re
from typing import Dict, List, Mapping, Optional

from siamsa_core.errors import ConfigError

HEADLINE = (('auc', 'AUC'), ('p20', 'P@20'), ('np20', 'NP@0.2'), ('np_auc', 'NP-AUC'))
CURVES = (
    ('success', 'success_curve', 'success_thresholds', 'auc', 'Overlap threshold',
     'Success rate', 'Success plots of OPE', 'AUC'),
    ('precision', 'precision_curve', 'precision_thresholds_px', 'p20',
     'Location error threshold (px)', 'Precision', 'Precision plots of OPE', 'P@20'),
    ('norm_precision', 'norm_precision_curve', 'norm_precision_thresholds', 'np_auc',
     'Normalised location error threshold', 'Normalised precision',
     'Normalised precision plots of OPE', 'NP-AUC'),
)


def _ranked(results: Mapping[str, Mapping], key: str = 'auc') -> List[str]:
    return sorted(results, key=lambda name: (-results[name][key], name))


def format_table(results: Mapping[str, Mapping], extra: Optional[Mapping[str, Mapping]] = None,
                 extra_columns: Optional[List[tuple]] = None) -> str:
    """A fixed-width table of the headline figures, one tracker a row, best AUC first.

    ``extra`` maps tracker -> ``{column key: value}`` for ``extra_columns`` ``(key, title,
    format)`` (e.g. frames/s in ``siamsa compare``).
    """
    extra_columns = extra_columns or []
    width = max([len('tracker')] + [len(n) for n in results])
    titles = [t for _, t in HEADLINE] + [t for _, t, _ in extra_columns]
    lines = [f'{"tracker":<{width}}  ' + '  '.join(f'{t:>8}' for t in titles)]
    lines.append('-' * len(lines[0]))
    for name in _ranked(results):
        cells = [f'{results[name][k]:8.3f}' for k, _ in HEADLINE]
        for key, _, fmt in extra_columns:
            value = (extra or {}).get(name, {}).get(key)
            cells.append(f'{value:{fmt}}' if value is not None else f'{"-":>8}')
        lines.append(f'{name:<{width}}  ' + '  '.join(cells))
    return '\n'.join(lines)


def markdown_table(results: Mapping[str, Mapping], extra: Optional[Mapping[str, Mapping]] = None,
                   extra_columns: Optional[List[tuple]] = None) -> str:
    """The headline table in Markdown (same rows as :func:`format_table`)."""
    extra_columns = extra_columns or []
    titles = ['tracker'] + [t for _, t in HEADLINE] + [t for _, t, _ in extra_columns]
    lines = ['| ' + ' | '.join(titles) + ' |', '|' + '---|' * len(titles)]
    for name in _ranked(results):
        cells = [name] + [f'{results[name][k]:.3f}' for k, _ in HEADLINE]
        for key, _, fmt in extra_columns:
            value = (extra or {}).get(name, {}).get(key)
            cells.append(f'{value:{fmt}}'.strip() if value is not None else '-')
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _safe(name: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', name)


def _figure():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError('plots need matplotlib (pip install matplotlib); the tables and JSON '
                          'work without it') from None
    figure = Figure(figsize=(6.4, 4.8), dpi=110)
    FigureCanvasAgg(figure)
    return figure


def plot_curves(results: Mapping[str, Mapping], kind: str, path: str, subtitle: str = '') -> str:
    """Write one OPE plot (``success``, ``precision`` or ``norm_precision``) of all trackers."""
    spec = {c[0]: c for c in CURVES}.get(kind)
    if spec is None:
        raise ConfigError(f'unknown plot kind {kind!r}')
    _, curve_key, x_key, rank_key, xlabel, ylabel, title, label = spec
    figure = _figure()
    axes = figure.add_subplot(1, 1, 1)
    for rank, name in enumerate(_ranked(results, rank_key)):
        result = results[name]
        axes.plot(result[x_key], result[curve_key], linewidth=2 if rank == 0 else 1.4,
                  label=f'{name} [{result[rank_key]:.3f}]')
    axes.set_xlim(min(results[name][x_key][0] for name in results),
                  max(results[name][x_key][-1] for name in results))
    axes.set_ylim(0, 1.0)
    axes.grid(True, alpha=0.4)
    axes.set_xlabel(xlabel)
    axes.set_ylabel(ylabel)
    axes.set_title(f'{title}{" - " + subtitle if subtitle else ""}', fontsize=11)
    loc = 'lower left' if kind == 'success' else 'lower right'
    axes.legend(loc=loc, fontsize=8, title=label, title_fontsize=8)
    figure.tight_layout()
    figure.savefig(path)
    return path


def plot_sv_histogram(profile: Mapping, path: str, dataset: str = '') -> str:
    """Bar chart of the paper's scale-variation profile (% of frames per |log2 R| bin)."""
    figure = _figure()
    axes = figure.add_subplot(1, 1, 1)
    edges = profile['bin_edges']
    axes.bar(edges[:-1], profile['percent'], width=edges[1] - edges[0], align='edge',
             edgecolor='black', color='tab:blue')
    axes.set_xlim(edges[0], edges[-1])
    axes.set_xlabel('|log2(area_t / area_1)|')
    axes.set_ylabel('frames (%)')
    axes.grid(True, axis='y', alpha=0.4)
    axes.set_title(f'Scale variation{" of " + dataset if dataset else ""}: '
                   f'{profile["sv_percent"]:.1f}% of {profile["frames"]} frames have SV '
                   f'(>{edges[-1]:g}: {profile["beyond_percent"]:.1f}%)', fontsize=10)
    figure.tight_layout()
    figure.savefig(path)
    return path


def _attribute_results(results: Mapping[str, Mapping]) -> Dict[str, Dict[str, Mapping]]:
    by_attribute: Dict[str, Dict[str, Mapping]] = {}
    for tracker, result in results.items():
        for attribute, figures in result.get('attributes', {}).items():
            by_attribute.setdefault(attribute, {})[tracker] = figures
    return dict(sorted(by_attribute.items()))


def write_report(results: Mapping[str, Mapping], out_dir: str,
                 sv_profile: Optional[Mapping] = None, dataset: str = '',
                 extra: Optional[Mapping[str, Mapping]] = None,
                 extra_columns: Optional[List[tuple]] = None) -> Dict[str, str]:
    """Write a report folder; returns ``{artifact: path}``.

    ``README.md`` (headline, per-video, per-attribute and SV tables), ``results.json``,
    ``success.png`` / ``precision.png`` / ``norm_precision.png``, ``attributes.csv`` and
    ``attributes/<ATTR>_<kind>.png``, ``sv_histogram.png`` / ``sv_histogram.csv``.
    """
    if not results:
        raise ConfigError('nothing to report: no tracker results')
    os.makedirs(out_dir, exist_ok=True)
    mode = next(iter(results.values()))['mode']
    written: Dict[str, str] = {}
    label = f'{dataset} ({mode} mode)' if dataset else f'{mode} mode'
    for kind, *_ in CURVES:
        written[kind] = plot_curves(results, kind, os.path.join(out_dir, kind + '.png'), label)

    lines = [f'# OPE report: {dataset or "dataset"}', '',
             f'Mode `{mode}`; {next(iter(results.values()))["num_videos"]} videos, '
             f'{next(iter(results.values()))["frames"]} frames. AUC = mean of the success curve; '
             'P@20 = precision at 20 px; NP@0.2 = normalised precision at 0.2; NP-AUC = mean of '
             'the normalised-precision curve (the headline NP of the MATLAB convention).', '',
             markdown_table(results, extra, extra_columns), '',
             '![success](success.png) ![precision](precision.png) '
             '![normalised precision](norm_precision.png)', '', '## Per video (AUC / P@20)', '']
    trackers = _ranked(results)
    videos = list(next(iter(results.values()))['videos'])
    lines.append('| video | ' + ' | '.join(trackers) + ' |')
    lines.append('|' + '---|' * (len(trackers) + 1))
    for video in videos:
        cells = [f'{results[t]["videos"][video]["auc"]:.3f} / '
                 f'{results[t]["videos"][video]["p20"]:.3f}' for t in trackers]
        lines.append(f'| {video} | ' + ' | '.join(cells) + ' |')

    by_attribute = _attribute_results(results)
    lines += ['', '## Per attribute', '']
    attr_dir = os.path.join(out_dir, 'attributes')
    csv_path = os.path.join(out_dir, 'attributes.csv')
    with open(csv_path, 'w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['attribute', 'videos', 'tracker'] + [k for k, _ in HEADLINE])
        for attribute, per_tracker in by_attribute.items():
            for tracker in _ranked(per_tracker):
                figures = per_tracker[tracker]
                writer.writerow([attribute, figures['num_videos'], tracker]
                                + [repr(figures[k]) for k, _ in HEADLINE])
    written['attributes_csv'] = csv_path
    if not by_attribute:
        lines.append('The dataset lists no attributes (add `attr/<video>.txt` files or an '
                     '`attr` list per video in a JSON index).')
    else:
        os.makedirs(attr_dir, exist_ok=True)
        lines.append('AUC per attribute (number of videos in brackets):')
        lines.append('')
        lines.append('| attribute | ' + ' | '.join(trackers) + ' |')
        lines.append('|' + '---|' * (len(trackers) + 1))
        for attribute, per_tracker in by_attribute.items():
            count = next(iter(per_tracker.values()))['num_videos']
            cells = [f'{per_tracker[t]["auc"]:.3f}' if t in per_tracker else '-'
                     for t in trackers]
            lines.append(f'| {attribute} ({count}) | ' + ' | '.join(cells) + ' |')
            for kind in ('success', 'precision'):
                path = os.path.join(attr_dir, f'{_safe(attribute)}_{kind}.png')
                plot_curves(per_tracker, kind, path, f'{attribute} ({count} videos)')
                written[f'{attribute}_{kind}'] = path
        lines += ['', 'Plots: `attributes/<ATTR>_success.png`, `attributes/<ATTR>_precision.png`.']

    if sv_profile is not None:
        written['sv_histogram'] = plot_sv_histogram(sv_profile,
                                                    os.path.join(out_dir, 'sv_histogram.png'),
                                                    dataset)
        sv_csv = os.path.join(out_dir, 'sv_histogram.csv')
        with open(sv_csv, 'w', newline='', encoding='utf-8') as handle:
            writer = csv.writer(handle)
            writer.writerow(['abs_log2_area_ratio_from', 'to', 'percent_of_frames'])
            edges = sv_profile['bin_edges']
            for low, high, value in zip(edges[:-1], edges[1:], sv_profile['percent']):
                writer.writerow([f'{low:.1f}', f'{high:.1f}', repr(value)])
        written['sv_csv'] = sv_csv
        lines += ['', '## Scale variation (the paper\'s SV profile)', '',
                  f'{sv_profile["sv_percent"]:.2f}% of {sv_profile["frames"]} frames show SV '
                  '(|log2(area_t / area_1)| > 1); '
                  f'{sv_profile["beyond_percent"]:.2f}% lie beyond '
                  f'{sv_profile["bin_edges"][-1]:g}.', '',
                  '![SV histogram](sv_histogram.png)']

    summary_path = os.path.join(out_dir, 'README.md')
    with open(summary_path, 'w', encoding='utf-8') as handle:
        handle.write('\n'.join(lines) + '\n')
    written['summary'] = summary_path
    json_path = os.path.join(out_dir, 'results.json')
    write_json(json_path, results, mode, dataset, sv_profile, extra)
    written['json'] = json_path
    return written


def results_document(results: Mapping[str, Mapping], mode: str, dataset: str = '',
                     sv_profile: Optional[Mapping] = None,
                     extra: Optional[Mapping[str, Mapping]] = None) -> Dict[str, object]:
    """The JSON document of ``siamsa eval``.

    ``{mode, dataset, trackers: {name: result}}``; with exactly one tracker its figures
    (``auc``, ``p20``, ``np20``, ``np_auc``, ``videos``, ...) are also at the top level.
    """
    document: Dict[str, object] = {'mode': mode, 'dataset': dataset}
    if len(results) == 1:
        name, result = next(iter(results.items()))
        document.update(result)
        document['tracker'] = name
    document['mode'] = mode
    document['trackers'] = {n: dict(r, **({'speed': extra[n]} if extra and n in extra else {}))
                            for n, r in results.items()}
    if sv_profile is not None:
        document['scale_variation'] = sv_profile
    return document


def write_json(path: str, results: Mapping[str, Mapping], mode: str, dataset: str = '',
               sv_profile: Optional[Mapping] = None,
               extra: Optional[Mapping[str, Mapping]] = None) -> str:
    """Write :func:`results_document` to ``path`` (NaN-free: figures are finite by design)."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump(results_document(results, mode, dataset, sv_profile, extra), handle, indent=1)
    return path
