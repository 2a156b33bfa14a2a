"""Evaluation: tables and reports for vision, audio and fusion."""
