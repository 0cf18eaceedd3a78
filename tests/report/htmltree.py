"""A small element tree of an HTML report (html.parser), for the report tests."""

from __future__ import annotations

from html.parser import HTMLParser

VOID = {"br", "wbr", "meta", "img", "hr", "input", "link"}


class Node:
    def __init__(self, tag: str, attrs: dict, parent: Node | None = None):
        self.tag, self.attrs, self.parent, self.children = tag, attrs, parent, []

    @property
    def classes(self) -> set:
        return set((self.attrs.get("class") or "").split())

    def text(self) -> str:
        out = []
        for c in self.children:
            out.append(c if isinstance(c, str) else c.text())
        return "".join(out)

    def iter(self):
        yield self
        for c in self.children:
            if isinstance(c, Node):
                yield from c.iter()

    def find_all(self, tag: str | None = None, cls: str | None = None, **attrs) -> list:
        return [
            n
            for n in self.iter()
            if (tag is None or n.tag == tag)
            and (cls is None or cls in n.classes)
            and all(n.attrs.get(k) == v for k, v in attrs.items())
        ]

    def find(self, tag=None, cls=None, **attrs) -> Node:
        found = self.find_all(tag, cls, **attrs)
        if not found:
            raise LookupError(f"no <{tag}> with class {cls!r} and {attrs}")
        return found[0]

    def rows(self) -> list[list[str]]:
        """A table's rows as lists of cell texts (header cells included)."""
        return [
            [c.text().strip() for c in tr.children if isinstance(c, Node) and c.tag in ("td", "th")]
            for tr in self.find_all("tr")
        ]


class _Builder(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.root = Node("#root", {})
        self.cur = self.root

    def handle_starttag(self, tag, attrs):
        node = Node(tag, dict(attrs), self.cur)
        self.cur.children.append(node)
        if tag not in VOID:
            self.cur = node

    def handle_startendtag(self, tag, attrs):
        self.cur.children.append(Node(tag, dict(attrs), self.cur))

    def handle_endtag(self, tag):
        n = self.cur
        while n is not None and n.tag != tag:
            n = n.parent
        if n is not None and n.parent is not None:
            self.cur = n.parent

    def handle_data(self, data):
        self.cur.children.append(data)


def parse(html: str) -> Node:
    b = _Builder()
    b.feed(html)
    b.close()
    return b.root


def external_references(root: Node) -> list:
    """Every reference to something outside the document."""
    out = []
    for n in root.iter():
        for key in ("src", "href", "xlink:href"):
            v = n.attrs.get(key)
            if v and not v.startswith(("#", "data:")):
                out.append((n.tag, key, v))
        if n.tag in ("link", "script", "iframe", "img", "object", "embed"):
            out.append((n.tag, "", ""))
    return out
