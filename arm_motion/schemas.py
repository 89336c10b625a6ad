"""The four nodes' parameter schemas together, and the documents made from them and from the
topic contract: ``config/gains.yaml``, the README's parameter tables and its topic table
(``python -m arm_motion.schemas gains|readme|topics``); test/test_architecture.py holds the
files to them."""
from __future__ import annotations

import sys
import textwrap

from arm_loop.settings import NODE_SCHEMAS
from arm_bag.parameters import SCHEMA as RECORDER
from arm_ros import contract
from arm_ros.params import Schema, markdown_table, yaml_text

# the loop's nodes and the recorder, which is no node of the loop
SCHEMAS: dict[str, Schema] = {**NODE_SCHEMAS, contract.RECORDER: RECORDER}
assert tuple(SCHEMAS) == contract.NODES, "a schema for every node of the contract"


def gains_yaml() -> str:
    """config/gains.yaml: every parameter of every node with its default, unit and meaning."""
    lines = ["# ROS 2 parameter file of the suite, generated from the nodes' schemas",
             "# (python -m arm_motion.schemas gains > config/gains.yaml; test/test_architecture.py",
             "# holds it to them): every parameter with its default. SI units and radians;",
             "# file parameters follow one rule: '' = the default, absolute as given, relative",
             "# against config/ if the file is there, else against the working directory.",
             "#   ros2 run arm_motion <node> --ros-args --params-file config/gains.yaml"]
    for node, schema in SCHEMAS.items():
        lines += ["", f"{node}:", "  ros__parameters:"]
        for param in schema:
            notes = [f"[{param.unit}]" if param.unit else "",
                     param.range_text() if not param.choices else "",
                     "run time" if param.runtime else ""]
            text = "; ".join(x for x in [param.description, *notes] if x)
            lines += textwrap.wrap(text, 96, initial_indent="    # ", subsequent_indent="    #   ")
            # a long list (the recorder's topics) goes on over lines, as YAML's flow style allows
            lines += textwrap.wrap(f"{param.name}: {yaml_text(param.default)}", 96,
                                   initial_indent="    ", subsequent_indent="      ",
                                   break_long_words=False, break_on_hyphens=False)
    return "\n".join(lines) + "\n"


def readme_tables() -> str:
    """The README's parameter tables, one per node."""
    return "\n\n".join(f"#### `{node}`\n\n{markdown_table(schema)}"
                       for node, schema in SCHEMAS.items()) + "\n"


def topic_table() -> str:
    """The README's table of every topic of the suite, from ``arm_ros.contract``."""
    rows = ["| topic | type | publisher | readers | QoS | meaning |",
            "|---|---|---|---|---|---|"]
    rows += [f"| `{t.name}` | {t.short_type} | {t.publisher} | {', '.join(t.readers)} | "
             f"{t.qos.name} | {t.meaning} |" for t in contract.TOPICS]
    return "\n".join(rows) + "\n"


DOCUMENTS = {"gains": gains_yaml, "readme": readme_tables, "topics": topic_table}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0] not in DOCUMENTS:
        print(f"usage: python -m arm_motion.schemas {'|'.join(DOCUMENTS)}", file=sys.stderr)
        return 2
    sys.stdout.write(DOCUMENTS[argv[0]]())
    return 0


if __name__ == "__main__":
    sys.exit(main())
