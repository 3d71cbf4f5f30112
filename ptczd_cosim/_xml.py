"""The one parser of the XML files the package reads (``.ssd``, ``.ssv``, an FMU's
``modelDescription.xml``): no DTD, no entity expansion, no network access."""

from __future__ import annotations

from pathlib import Path

from lxml import etree

__all__ = ["parse_xml"]


def parse_xml(source: Path | bytes, name: str | Path, what: str, error: type[Exception],
              via: str = "") -> etree._Element:
    """Parse an XML document (a file, or its bytes) into its root element.

    Parameters
    ----------
    source : Path or bytes
        The file, or the document's bytes (a member read from an archive).
    name : str or Path
        What the messages call the document (its path, ``"plant.fmu: modelDescription.xml"``).
    what : str
        The kind of document, for messages (``".ssd"``, ``"model description"``).
    error : type
        The exception raised (the caller's layer: a system input or an FMU error).
    via : str
        Appended to the messages (``" (referenced by ...)"``).

    Raises
    ------
    error
        For XML that is not well formed (the message has the line), a file that cannot be read,
        or a document type declaration (DTDs and entities have no place in these files;
        refusing them rules out entity expansion).
    """
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False)
    try:
        if isinstance(source, bytes):
            tree = etree.fromstring(source, parser).getroottree()
        else:
            tree = etree.parse(str(source), parser)
    except etree.XMLSyntaxError as exc:
        raise error(f"{name}: not well-formed XML{via}: {exc.msg}") from None
    except OSError as exc:
        raise error(f"{name}: cannot be read{via}: {exc}") from None
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise error(f"{name}: has a document type declaration (<!DOCTYPE>); DTDs and "
                    f"entities are not allowed in {what} files")
    return tree.getroot()
