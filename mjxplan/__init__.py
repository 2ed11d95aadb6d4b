"""mjxplan: training data for learning-based motion planning on MuJoCo/MJX and OMPL.

The library API mirrors the CLI steps: scene families (`mjxplan.scenes`),
validity checking (`mjxplan.validity`), experts, generation, codecs and
MPNet. Import what you need; nothing heavy is imported here.
"""
__version__ = "0.1.0"
