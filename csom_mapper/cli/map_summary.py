"""What a map holds, in a few lines or as JSON: for `csom map summary` and the end of `csom launch`.

The figures are the map's own (`ConstructiveSOM.stats`); each reported victim (active or
confirmed, csom_mapper.core.victims) gets its state, support and route from the entrance over
trusted edges (the route `csom/plan_to_victim` gives), or none; the others are counted by
state, not listed.
"""

from __future__ import annotations

from typing import Any

from csom_mapper.core.observation import NodeClass
from csom_mapper.core.som import ConstructiveSOM

__all__ = ['summary_dict', 'summary_text']


def summary_dict(som: ConstructiveSOM) -> dict[str, Any]:
    """Sizes, datum and every victim with its route length (m, None when unreachable)."""
    stats = som.stats
    victims = []
    hidden: dict[str, int] = {}
    for node in som.nodes:
        if node.kind is not NodeClass.VICTIM:
            continue
        record = som.victim(node.id)
        if not som.is_shown(node.id):
            key = 'merged' if record.merged_into is not None else record.state.value
            hidden[key] = hidden.get(key, 0) + 1
            continue
        path = som.route_to_victim(node.id)
        victims.append({'id': node.id, 'position': list(node.position),
                        'confidence': node.confidence, 'hits': node.hits, 'fixed': node.fixed,
                        'state': record.state.value, 'support': record.support,
                        'route_m': None if path is None else som.route_length(path),
                        'route_nodes': None if path is None else len(path)})
    return {'frame': som.frame, 'datum': None if som.datum is None else list(som.datum),
            **{k: stats[k] for k in ('nodes', 'waypoints', 'victims', 'fixed', 'edges',
                                     'trusted_edges', 'observations')},
            'reachable_victims': sum(1 for v in victims if v['route_m'] is not None),
            'victim_nodes': victims, 'unreported_victims': dict(sorted(hidden.items()))}


def summary_text(som: ConstructiveSOM) -> str:
    """The summary as lines for a terminal: one for the map, one per victim."""
    d = summary_dict(som)
    datum = ('first fix not seen yet' if d['datum'] is None
             else ', '.join(f'{v:.7g}' for v in d['datum']))
    lines = [f'map: {d["nodes"]} nodes ({d["waypoints"]} waypoints, {d["victims"]} victims, '
             f'{d["fixed"]} fixed), {d["edges"]} edges ({d["trusted_edges"]} trusted), '
             f'{d["observations"]} observations; frame {d["frame"]}, datum {datum}']
    for v in d['victim_nodes']:
        x, y, _ = v['position']
        route = (f'route {v["route_m"]:.2f} m over {v["route_nodes"]} nodes from the entrance'
                 if v['route_m'] is not None else 'NOT reachable from the entrance')
        lines.append(f'  victim {v["id"]} at ({x:.2f}, {y:.2f}): {v["state"]}, confidence '
                     f'{v["confidence"]:.2f}, support {v["support"]:.1f}, {v["hits"]} hits, '
                     f'{route}')
    lines.append(f'victims reachable from the entrance: {d["reachable_victims"]} of '
                 f'{len(d["victim_nodes"])} reported')
    if d['unreported_victims']:
        lines.append('not reported: ' + ', '.join(
            f'{n} {state}' for state, n in d['unreported_victims'].items()))
    return '\n'.join(lines)
