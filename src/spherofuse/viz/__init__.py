"""Seeing the fusion: rendered frames, videos, viewer and report (reads run folders only)."""
