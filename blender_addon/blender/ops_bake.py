"""The Bake operator: synchronous ``execute()`` (headless, scripts, batch) and, in the UI, a
modal run that shows progress and stops on Esc. Errors are reported and change nothing."""

from __future__ import annotations

import time

import bpy

from . import report_text
from .bake import BakeResult, bake, bake_steps, user_errors, why_not_bakeable
from .props import bake_options


def one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def done_message(res: BakeResult) -> str:
    return report_text.done_message(res.summary, res.frames, res.timings_s["total_s"])


def report_done(op, res: BakeResult) -> None:
    """The result line, then each feasibility suggestion (or model note) as a warning."""
    op.report({"INFO"}, done_message(res))
    for text in report_text.warnings(res.summary):
        op.report({"WARNING"}, text)


class PIB_OT_bake(bpy.types.Operator):
    """Simulate the motion between the keys and write it as an action (Esc cancels)"""

    bl_idname = "physics_inbetween.bake"
    bl_label = "Bake Physics In-between"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        reason = why_not_bakeable(context.active_object)
        if reason:
            cls.poll_message_set(reason)
        return reason is None

    def execute(self, context):
        obj = context.active_object
        reason = why_not_bakeable(obj)
        if reason:
            self.report({"ERROR"}, reason)
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            res = bake(context.scene, obj, bake_options(obj.physics_inbetween),
                       progress=lambda f: wm.progress_update(int(100 * f)))
        except user_errors() as exc:
            self.report({"ERROR"}, one_line(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        report_done(self, res)
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        obj = context.active_object
        self._obj = obj
        self._steps = bake_steps(context.scene, obj, bake_options(obj.physics_inbetween))
        obj.physics_inbetween.is_baking = True
        obj.physics_inbetween.progress = 0.0
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.02, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _finish(self, context) -> None:
        self._steps.close()  # a cancelled engine closes its simulation; nothing was written
        context.window_manager.event_timer_remove(self._timer)
        self._obj.physics_inbetween.is_baking = False
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def modal(self, context, event):
        if event.type == "ESC":
            self._finish(context)
            self.report({"WARNING"}, "bake cancelled; nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        settings = self._obj.physics_inbetween
        until = time.perf_counter() + 0.05  # keep the UI responsive
        try:
            while time.perf_counter() < until:
                item = next(self._steps)
                if isinstance(item, BakeResult):
                    self._finish(context)
                    report_done(self, item)
                    return {"FINISHED"}
                settings.progress = item
        except user_errors() as exc:
            self._finish(context)
            self.report({"ERROR"}, one_line(exc))
            return {"CANCELLED"}
        except BaseException:
            self._finish(context)
            raise
        for area in context.screen.areas if context.screen else ():
            if area.type == "VIEW_3D":
                area.tag_redraw()
        return {"RUNNING_MODAL"}


CLASSES = (PIB_OT_bake,)
