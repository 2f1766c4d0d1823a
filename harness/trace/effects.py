"""The effects a scene declares (no OpenCL here: configs parse them when they load).

- `diffuse`: Lambertian shading with the viewer-facing geometric normal and the scene's point light;
  always on (the paper's only effect).
- `shadows`: one shadow ray per primary hit towards the light.
- `ao` or `ao:N`: N ambient occlusion rays (default 8) in the hemisphere of each primary hit.
`Effects.defines` are what `harness.trace.shading.Renderer` compiles in: an effect that is not
declared has neither code in the program nor a launch in the frame.
"""

from __future__ import annotations

from dataclasses import dataclass

from harness.errors import GridbenchError

EFFECTS = ("diffuse", "shadows", "ao")
DEFAULT_AO_SAMPLES = 8


@dataclass(frozen=True)
class Effects:
    shadows: bool = False
    ao_samples: int = 0  # 0: no ambient occlusion

    @classmethod
    def parse(cls, effects) -> Effects:
        shadows, ao = False, 0
        seen: dict[str, str] = {}
        for e in effects or ("diffuse",):
            name, _, arg = str(e).replace("=", ":").partition(":")
            if name in seen:
                raise GridbenchError(f"effect {e!r}: {name} is already given as {seen[name]!r}; give each effect once")
            seen[name] = str(e)
            if name == "diffuse" and not arg:
                continue
            if name == "shadows" and not arg:
                shadows = True
            elif name == "ao":
                try:
                    ao = int(arg) if arg else DEFAULT_AO_SAMPLES
                except ValueError:
                    ao = -1
                if not 1 <= ao <= 256:
                    raise GridbenchError(f"effect {e!r}: ao takes a ray count from 1 to 256 (ao:16)")
            else:
                raise GridbenchError(f"unknown effect {e!r}: choose from {', '.join(EFFECTS)} (ao:N for N rays)")
        return cls(shadows, ao)

    def defines(self) -> dict[str, object]:
        d: dict[str, object] = {}
        if self.shadows:
            d["EFFECT_SHADOWS"] = True
        if self.ao_samples:
            d.update(EFFECT_AO=True, AO_SAMPLES=self.ao_samples)
        return d

    @property
    def names(self) -> tuple[str, ...]:
        return (
            ("diffuse",)
            + (("shadows",) if self.shadows else ())
            + ((f"ao:{self.ao_samples}",) if self.ao_samples else ())
        )
