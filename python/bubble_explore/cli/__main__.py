from bubble_explore.cli import app

app()
