"""Built-in backbones."""

from flint.core.hookspecs import Register, hookimpl


@hookimpl
def register_backbones(register: Register) -> None:
    from flint.plugins.backbones.dinov3 import DinoV3ViTS16
    from flint.plugins.backbones.efficientnet import EfficientNetLite0

    register(EfficientNetLite0)
    register(DinoV3ViTS16)
