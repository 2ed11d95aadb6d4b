"""The text syntax that Open Inventor 2.1, VRML 1.0 and VRML 2.0 (VRML97) files share.

A file is a list of nodes: ``[DEF name] Type { field value ... child ... }``,
``USE name`` for a shared node. A field's value is a number run, a word, a
quoted string, a ``[ ... ]`` list, or a node (``coord Coordinate { ... }``,
``children [ Shape { ... } ... ]``, ``NULL``): node values go in `Node.links`,
the others stay tokens in `Node.fields`. Inventor's inline children go in
`Node.children`. ``ROUTE a.b TO c.d`` statements (event wiring, no geometry) are
skipped; ``PROTO`` definitions are refused, naming the line.
"""
from __future__ import annotations

import re

from ..errors import UserError

_TOKEN = re.compile(r'#[^\n]*|"(?:[^"\\]|\\.)*"|[{}\[\](),|]|[^\s{}\[\](),|"#]+')
NUMBER = re.compile(r"^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?$|^0[xX][0-9a-fA-F]+$")
_TYPE = re.compile(r"^[A-Za-z_][\w]*$")
MAX_DEPTH = 200  # scene graphs nest a few levels; thousands is an attack on the recursive parser


class Node:
    __slots__ = ("type", "fields", "links", "children", "line")

    def __init__(self, type_: str, line: int):
        self.type, self.fields, self.links, self.children, self.line = type_, {}, {}, [], line


class Parser:
    def __init__(self, text: str, source: str):
        self.source = source
        self.tokens: list[tuple[str, int]] = [(m.group(0), m.start()) for m in _TOKEN.finditer(text)
                                              if not m.group(0).startswith("#")]
        self.text = text
        self.i = 0
        self.depth = 0
        self.defs: dict[str, Node] = {}

    def line_of(self, pos: int) -> int:
        return self.text.count("\n", 0, pos) + 1

    def err(self, msg: str, pos: int | None = None) -> UserError:
        if pos is None:
            pos = self.tokens[min(self.i, len(self.tokens) - 1)][1] if self.tokens else 0
        return UserError(f"{self.source}: line {self.line_of(pos)}: {msg}")

    def peek(self, k: int = 0) -> str | None:
        j = self.i + k
        return self.tokens[j][0] if j < len(self.tokens) else None

    def next(self) -> str:
        if self.i >= len(self.tokens):
            raise self.err("unexpected end of file")
        tok = self.tokens[self.i][0]
        self.i += 1
        return tok

    def expect(self, tok: str) -> None:
        got = self.next()
        if got != tok:
            raise self.err(f"expected {tok!r}, found {got!r}", self.tokens[self.i - 1][1])

    def parse_file(self) -> list[Node]:
        nodes = []
        while self.peek() is not None:
            if not self._skip_statement():
                nodes.append(self.parse_node())
        return nodes

    def _skip_statement(self) -> bool:
        """Skip a ROUTE; refuse a PROTO. True when something was skipped."""
        t = self.peek()
        if t in ("PROTO", "EXTERNPROTO"):
            raise self.err(f"{t} definitions are not supported (expand the prototype's nodes in the file)")
        if t == "ROUTE":
            self.i += 4  # ROUTE from.field TO to.field
            return True
        return False

    def _node_ahead(self, k: int = 0) -> bool:
        t = self.peek(k)
        return t in ("DEF", "USE") or (t is not None and bool(_TYPE.match(t)) and self.peek(k + 1) == "{")

    def parse_node(self) -> Node:
        pos = self.tokens[self.i][1] if self.i < len(self.tokens) else 0
        self.depth += 1
        if self.depth > MAX_DEPTH:  # Python's own recursion limit would otherwise end it with a traceback
            raise self.err(f"nodes nested deeper than {MAX_DEPTH} levels", pos)
        try:
            return self._parse_node(pos)
        finally:
            self.depth -= 1

    def _parse_node(self, pos: int) -> Node:
        tok = self.next()
        if tok == "USE":
            name = self.next()
            if name not in self.defs:
                raise self.err(f"USE of undefined node {name!r}", pos)
            return self.defs[name]
        name = None
        if tok == "DEF":
            name, tok = self.next(), self.next()
        if not _TYPE.match(tok):
            raise self.err(f"expected a node type, found {tok!r}", pos)
        node = Node(tok, self.line_of(pos))
        if name is not None:
            self.defs[name] = node
        self.expect("{")
        while True:
            t = self.peek()
            if t is None:
                raise self.err(f"unclosed {{ of {node.type} node (line {node.line})")
            if t == "}":
                self.i += 1
                return node
            if self._skip_statement():
                continue
            if t in ("DEF", "USE") or self.peek(1) == "{":
                node.children.append(self.parse_node())
                continue
            self.i += 1
            if t == "fields" and self.peek() == "[":  # extension-node field declarations
                self._list()
            elif self._node_ahead():
                node.links[t] = [self.parse_node()]
            elif self.peek() == "NULL":
                self.i += 1
                node.links[t] = []
            elif self.peek() == "[" and self._node_ahead(1):
                node.links[t] = self._node_list()
            else:
                node.fields[t] = self._value()

    def _node_list(self) -> list[Node]:
        self.expect("[")
        out = []
        while True:
            t = self.peek()
            if t is None:
                raise self.err("unclosed [ of a node list")
            if t == "]":
                self.i += 1
                return out
            if t == ",":
                self.i += 1
            elif not self._skip_statement():
                out.append(self.parse_node())

    def _list(self) -> list[str]:
        self.expect("[")
        out = []
        while True:
            t = self.next()
            if t == "]":
                return out
            if t != ",":
                out.append(t)

    def _value(self) -> list[str]:
        t = self.peek()
        if t == "[":
            return self._list()
        if t == "(":
            out = []
            self.i += 1
            while (t := self.next()) != ")":
                out.append(t)
            return out
        out = []
        while self.peek() is not None and NUMBER.match(self.peek()):
            out.append(self.next())
        if not out and self.peek() not in (None, "{", "}", "[", "]"):
            out.append(self.next())
        return out
