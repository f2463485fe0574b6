"""Renderer protocol and backends: ``opengl`` (fast default), ``raycast`` (exact reference), ``blender``."""

from activescene.render.annotate import view_annotations
from activescene.render.base import RENDERERS, RenderConfig, Renderer, RenderOutput, make_renderer

__all__ = ["RENDERERS", "RenderConfig", "RenderOutput", "Renderer", "make_renderer", "view_annotations"]
