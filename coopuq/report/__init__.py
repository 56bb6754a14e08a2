"""Result tables (Markdown, CSV, LaTeX) and figures from run directories."""
