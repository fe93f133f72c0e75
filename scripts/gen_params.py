#!/usr/bin/env python3
"""Write the files generated from the ROS parameter declarations (gate_sim.ros.param_decl):
``src/gate_policy/config/gate_policy.yaml`` and ``src/gate_sim/config/gate_sim.yaml``, and the
parameter tables in docs/flight.md and docs/sysid.md (between their ``BEGIN generated`` / ``END
generated`` markers).

``python3 scripts/gen_params.py`` (inside ``source scripts/env.sh``) rewrites them;
``--check`` only reports the stale ones (exit 1). ``tests/test_params_generated.py`` runs the
check.
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def generated(root=ROOT):
    """``{path relative to root: the text it must have}``."""
    from gate_policy import cmd_vel_marker, node_params, step_test_node
    from gate_sim.ros import param_decl, sim_params

    out = {
        "src/gate_policy/config/gate_policy.yaml": param_decl.render_yaml(
            node_params.PARAMS, node_params.YAML_HEADER, node_params.YAML_FOOTER),
        "src/gate_sim/config/gate_sim.yaml": param_decl.render_yaml(
            sim_params.PARAMS, sim_params.YAML_HEADER),
    }
    doc = "docs/flight.md"
    with open(os.path.join(root, doc)) as f:
        text = f.read()
    for key, table in (("gate_policy", node_params.PARAMS), ("gate_sim", sim_params.PARAMS),
                       ("cmd_vel_marker", cmd_vel_marker.PARAMS)):
        text = param_decl.replace_block(text, key + " parameters",
                                        param_decl.render_markdown(table))
    out[doc] = text
    doc = "docs/sysid.md"
    with open(os.path.join(root, doc)) as f:
        text = f.read()
    out[doc] = param_decl.replace_block(text, "step_test parameters",
                                        param_decl.render_markdown(step_test_node.PARAMS))
    return out


def stale(root=ROOT):
    """The paths whose checked-in text differs from :func:`generated`."""
    bad = []
    for rel, text in sorted(generated(root).items()):
        with open(os.path.join(root, rel)) as f:
            if f.read() != text:
                bad.append(rel)
    return bad


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true",
                    help="only report stale files (exit 1 when any)")
    args = ap.parse_args(argv)
    if args.check:
        bad = stale()
        for rel in bad:
            print("stale: %s (run python3 scripts/gen_params.py)" % rel)
        return 1 if bad else 0
    for rel, text in sorted(generated().items()):
        with open(os.path.join(ROOT, rel), "w") as f:
            f.write(text)
        print("wrote %s" % rel)
    return 0


if __name__ == "__main__":
    sys.exit(main())
