"""The sample session bundled with gonioflow, written by ``gonioflow synth session``."""
