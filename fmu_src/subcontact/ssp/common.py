"""What SSP export and import share: the XML namespaces, our annotation type, the error."""

from __future__ import annotations

from ..scenario import ScenarioError

__all__ = ["ANNOTATION", "SC_NS", "NS", "SspError", "q", "local", "children", "sc_annotations"]

#: annotation type of what SSP has no element for (delayed connections, roles, the run's name)
ANNOTATION = "org.subcontact"
SC_NS = "https://subcontact.invalid/SSP/annotations/1"


class SspError(ScenarioError):
    """An SSP archive we cannot run: the message names the file, the element and what is unsupported."""

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "sc": "https://subcontact.invalid/SSP/annotations/1",
}


def q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"



def local(el) -> str:
    """The local name (without namespace) of an element."""
    from lxml import etree
    return etree.QName(el).localname


def children(el, tag: str, ns: str = "ssd"):
    return el.findall(q(ns, tag))


def sc_annotations(el):
    """Our annotations (type org.subcontact) of an element: {tag: attributes}."""
    out = {}
    for anns in children(el, "Annotations"):
        for ann in anns.findall(q("ssc", "Annotation")):
            if ann.get("type") == ANNOTATION:
                for child in ann:
                    if isinstance(child.tag, str):        # not a comment or processing instruction
                        out[local(child)] = dict(child.attrib)
    return out


