from datagen.cli import run

run()
