"""A recording stand-in for a panel's ``layout``, to test ``Panel.draw`` headless."""

from __future__ import annotations

from types import SimpleNamespace

import bpy


class Layout:
    """Records what a panel draws; every sub-layout records into the same list."""

    def __init__(self, log=None, alert=False):
        self.log = [] if log is None else log
        self.alert = alert
        self.active = self.enabled = True
        self.scale_y = 1.0

    def _sub(self, *args, **kw):
        return Layout(self.log, self.alert)

    row = column = box = split = _sub

    def label(self, text="", icon="NONE"):
        self.log.append(("label", text, self.alert))

    def operator(self, idname, text="", icon="NONE"):
        self.log.append(("operator", idname, self.alert))
        return SimpleNamespace()

    def prop(self, data, name, **kw):
        self.log.append(("prop", name, self.alert))

    def prop_search(self, data, name, search_data, search_name, text=""):
        self.log.append(("prop_search", getattr(data, name), self.alert))

    def progress(self, factor=0.0, type="BAR", text=""):
        self.log.append(("progress", text, self.alert))

    def texts(self, kind="label"):
        return [t for k, t, _ in self.log if k == kind]


def draw(panel_cls) -> Layout:
    layout = Layout()
    panel_cls.draw(SimpleNamespace(layout=layout), bpy.context)
    return layout
