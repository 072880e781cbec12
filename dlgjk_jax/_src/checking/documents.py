"""YAML and JSON documents read safely: the one reading rule of path files.

`read_text` reads at most `MAX_FILE_BYTES` (UTF-8, or UTF-16 with a byte-order mark);
`parse_document` gives the one document of a YAML or JSON text, refusing duplicate
keys (a key given twice would silently keep one value), several YAML documents,
nesting too deep to parse and YAML aliases that repeat more than `MAX_ALIAS_NODES`
nodes or hold themselves (counted on the node graph, before any Python object is
built). Every refusal is a one-line `ValueError` naming the file.
"""

from __future__ import annotations

from .ros_messages import short_repr

MAX_FILE_BYTES = 256 * 2**20
"""The largest path file read (bytes): a longer one is refused before parsing."""
MAX_ALIAS_NODES = 1_000_000
"""The most YAML nodes (lists and mappings and the nodes in them) that aliases (`*name`)
may repeat in one document, all aliases together: a few bytes of aliases can stand for
millions of points (an alias bomb), and are refused before the document is built."""
UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")
"""The byte-order marks of UTF-16 text."""


def read_text(path, what: str) -> str:
    """The text of a path file of at most `MAX_FILE_BYTES`: UTF-16 if it starts with a
    UTF-16 byte-order mark, else UTF-8 (with or without one)."""
    with open(path, "rb") as f:
        data = f.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ValueError(f"{path}: larger than {MAX_FILE_BYTES // 2**20} MiB: not a path file")
    encoding = "utf-16" if data[:2] in UTF16_BOMS else "utf-8-sig"
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{path}: not {encoding.upper().removesuffix('-SIG')} text (byte {err.start}): save "
            f"the {what} as UTF-8"
        ) from None


def parse_document(path, text: str, kind: str):
    """The one document of a YAML or JSON text.

    Raises:
      ValueError: not YAML/JSON (with the line), several YAML documents, nesting
        too deep to parse, aliases repeating more than `MAX_ALIAS_NODES` nodes or
        holding themselves; names the file.
    """
    if not text.strip():
        raise ValueError(f"{path}: empty file")
    try:
        if kind == "json":
            import json

            try:
                return json.loads(text, object_pairs_hook=_unique_json_keys)
            except json.JSONDecodeError as err:
                raise ValueError(
                    f"{path}: not JSON: {err.msg} (line {err.lineno}, column {err.colno})"
                ) from None
        import yaml

        try:
            documents = [d for d in yaml.load_all(text, Loader=_yaml_loader()) if d is not None]
        except _AliasError as err:
            raise ValueError(f"{path}: {err}") from None
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            problem = getattr(err, "problem", None) or str(err).splitlines()[0]
            raise ValueError(f"{path}: not YAML: {problem}{where}") from None
    except RecursionError:
        raise ValueError(f"{path}: nested too deeply to be a trajectory message") from None
    except ValueError as err:  # json's digit limit for integers
        if str(err).startswith(f"{path}:"):
            raise
        raise ValueError(f"{path}: not {kind.upper()}: {str(err).splitlines()[0]}") from None
    if len(documents) != 1:
        raise ValueError(
            f"{path}: {len(documents) or 'no'} YAML documents (messages): save exactly one "
            f"message (rostopic echo -n 1 / ros2 topic echo --once)"
        )
    return documents[0]


YAML12_EXPONENT_FLOAT = r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"
"""`1e-05`: a float in YAML 1.2 (and as C++ and many YAML writers print it), a string to
PyYAML's YAML 1.1 rules, which want a dot (`1.0e-05`)."""


def _unique_json_keys(pairs: list) -> dict:
    """A JSON object from its (key, value) pairs; a key given twice is refused (json
    keeps the last silently, and another reader may keep the first: a trajectory
    point with two `positions` would then be checked as one state and run as another).
    """
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {short_repr(key)} in one JSON object")
        out[key] = value
    return out


class _AliasError(ValueError):
    """YAML aliases that repeat too much, or a node holding itself (no file named)."""


def _check_aliases(root) -> None:
    """Refuse a composed YAML document (its node graph, before any object is built)
    whose aliases repeat more than `MAX_ALIAS_NODES` list and mapping nodes in all, or
    in which a node holds itself.

    A node met a second time on the walk is an alias; it repeats its whole subtree,
    aliases inside it included, counted from that subtree's size (memoised), so the
    walk is linear in the distinct nodes and the alias uses: a billion-laughs bomb is
    refused after a few hundred steps. Scalars are not counted (repeating one costs an
    alias in the text), and the walk is iterative: nesting as deep as the parser allows
    does not recurse here.

    Raises:
      _AliasError: naming the bound, or the line of the node that holds itself.
    """
    import yaml

    size: dict[int, int] = {}  # id(list or mapping node) -> nodes below it, aliases expanded
    on_path: set[int] = set()
    repeated = 0
    stack = [(root, iter(_node_children(root)), 1)]
    on_path.add(id(root))
    while stack:
        node, children, total = stack.pop()
        for child in children:
            if isinstance(child, yaml.ScalarNode):
                total += 1
            elif id(child) in size:  # met before: an alias
                total += size[id(child)]
                repeated += size[id(child)]
                if repeated > MAX_ALIAS_NODES:
                    raise _AliasError(
                        f"YAML aliases (*name) repeat more than {MAX_ALIAS_NODES:,} nodes, the "
                        f"most a path file's aliases may repeat: refused (an alias bomb?)"
                    )
            elif id(child) in on_path:
                line = child.start_mark.line + 1 if child.start_mark else "?"
                raise _AliasError(
                    f"line {line}: a YAML alias inside the node it names (a node holding "
                    f"itself): not a trajectory message"
                )
            else:
                stack.append((node, children, total))
                stack.append((child, iter(_node_children(child)), 1))
                on_path.add(id(child))
                break
        else:
            on_path.discard(id(node))
            size[id(node)] = total
            if stack:
                parent, rest, parent_total = stack.pop()
                stack.append((parent, rest, parent_total + total))


def _node_children(node) -> list:
    """The nodes in a YAML node: a list's items, a mapping's keys and values."""
    import yaml

    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    if isinstance(node, yaml.SequenceNode):
        return node.value
    return []


def _yaml_loader():
    """safe_load's loader (libyaml's when there), with YAML 1.2's exponent floats,
    duplicate keys refused (as `_unique_json_keys`) and aliases bounded
    (`_check_aliases`)."""
    import re

    import yaml

    class Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
        def construct_document(self, node):
            _check_aliases(node)
            return super().construct_document(node)

        def construct_mapping(self, node, deep=False):
            if isinstance(node, yaml.MappingNode):
                self.flatten_mapping(node)  # merge keys (<<) first, as safe_load does
                seen = set()
                for key_node, _ in node.value:
                    key = self.construct_object(key_node, deep=deep)
                    try:
                        new = key not in seen
                        seen.add(key)
                    except TypeError:  # an unhashable key: the base class refuses it
                        continue
                    if not new:
                        raise yaml.constructor.ConstructorError(
                            None, None, f"duplicate key {short_repr(key)}", key_node.start_mark
                        )
            return super().construct_mapping(node, deep=deep)

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float", re.compile(YAML12_EXPONENT_FLOAT), list("-+0123456789")
    )
    return Loader
