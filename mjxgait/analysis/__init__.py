"""Gait analysis: the human reference, cross-correlation scores, gait events and measures, objective terms, rhythm analysis."""
