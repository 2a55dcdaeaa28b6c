"""Randomised worlds: light, materials, the ball's shade, look-alikes, occlusion and the camera.

Every factor that breaks a colour threshold can be switched on alone (``factors=("haze",)``), so a
lesson can show which one breaks what; :data:`FACTORS` switches them all on. A draw is seeded:

    conditions = randomize.draw(rng, factors=("light_colour",))   # pure: what to show
    randomize.apply(world, conditions)                             # the world shows it
    bgr = conditions.camera(world.render())                        # the camera's own effects

:func:`randomize` does the three steps of drawing and applying in one call. Scene factors change
the MuJoCo model (lights, materials, colours, props); camera factors (noise, exposure, haze) act on
the image, as a real sensor and the air in front of it would. Lights cast no shadows: in software
rendering a shadow map costs ~15x the frame (DESIGN.md), so the side spot and back-light change
where light comes from, not what it hides.
"""

import math
import weakref
from dataclasses import asdict, dataclass, replace

import numpy as np

from q1course import _checks

FACTORS = (
    "light_colour",
    "intensity",
    "light_direction",
    "haze",
    "materials",
    "ball_shade",
    "distractors",
    "occlusion",
    "camera",
)
"""The factors :func:`draw` can randomise, each switchable alone."""

LIGHTS = ("overhead", "side_spot", "back_light")
"""Where the main light comes from: above (the default), a spot from one side, behind the ball."""

FLOORS = {
    "grey_tiles": (1.0, 1.0, 1.0),
    "light_tiles": (1.35, 1.35, 1.3),
    "dark_tiles": (0.55, 0.55, 0.6),
    "wood": (1.25, 0.78, 0.45),
    "terracotta": (1.45, 0.62, 0.42),
}
"""Floor tints (multiplying the grey checker texture); wood and terracotta look red to a hue box."""

WALLS = {
    "blue_grey": (0.55, 0.65, 0.72),
    "white": (0.85, 0.85, 0.83),
    "orange": (0.9, 0.45, 0.15),
    "pink": (0.95, 0.55, 0.65),
    "wood": (0.6, 0.38, 0.22),
}
"""Wall colours (RGB 0..1)."""

DISTRACTOR_COLOURS = {
    "orange_box": (1.0, 0.45, 0.05),
    "magenta_box": (0.95, 0.35, 0.6),  # pink
    "red_block": (0.7, 0.3, 0.2),  # terracotta
}
"""Colours of the look-alike props (RGB 0..1): orange, pink and terracotta."""

HELD_OUT = {"colour_temperature": (2000.0, 2800.0), "floor": "terracotta"}
"""Conditions only the test split draws: the warmest tungsten light and the terracotta floor."""

_TEMPERATURE = (2000.0, 10000.0)  # kelvin: candle-warm tungsten to cool LED / overcast sky
_DEFAULT_TEMPERATURE = 6500.0  # white
_BALL_DEFAULT = (0.8, 0.06, 0.05)
_BALL_RADIUS = 0.04  # metres, as sim.BALL_RADIUS (not imported: this module loads no MuJoCo)
_OCCLUDER_HALF_WIDTH = 0.06  # metres, the occluder box's half-size across the line of sight


@dataclass(frozen=True)
class Conditions:
    """What one randomised scene shows (all plain numbers and names, JSON-friendly).

    Attributes
    ----------
    colour_temperature : float
        Light colour in kelvin (2000 warm tungsten .. 10000 cool LED; 6500 is white).
    intensity : float
        Light brightness relative to the default (0.1 night .. 1.6 bright).
    light : str
        One of :data:`LIGHTS`.
    haze : float
        Fraction of each pixel replaced by grey-white haze, 0..0.6.
    floor, wall : str
        Keys of :data:`FLOORS` and :data:`WALLS`.
    ball_rgb : tuple of float
        The ball's colour, RGB 0..1 (dark to bright red).
    distractors : tuple of str
        Look-alike props in view (keys of :data:`DISTRACTOR_COLOURS`).
    occlusion : float
        How far the occluder reaches across the ball's width, 0 (none) .. 0.7.
    noise : float
        Standard deviation of the camera's Gaussian noise, in 8-bit levels.
    exposure : float
        Camera gain: < 1 under-, > 1 overexposed.
    ball_present : bool
        False: the ball stands behind the robot, out of view.
    ball_distance, ball_bearing : float
        Where the ball stands from the robot: metres, and radians (+ left) from its heading.
    seed : int
        Seeds the placement of props and the camera noise.
    """

    colour_temperature: float = _DEFAULT_TEMPERATURE
    intensity: float = 1.0
    light: str = "overhead"
    haze: float = 0.0
    floor: str = "grey_tiles"
    wall: str = "blue_grey"
    ball_rgb: tuple = _BALL_DEFAULT
    distractors: tuple = ()
    occlusion: float = 0.0
    noise: float = 0.0
    exposure: float = 1.0
    ball_present: bool = True
    ball_distance: float = 1.5
    ball_bearing: float = 0.0
    seed: int = 0

    def to_dict(self):
        """The conditions as a JSON-ready dict."""
        d = asdict(self)
        d["ball_rgb"], d["distractors"] = list(self.ball_rgb), list(self.distractors)
        return d

    def camera(self, bgr):
        """Apply the camera's effects (haze, exposure, noise) to a rendered BGR uint8 image.

        The noise is seeded by :attr:`seed`, so the same conditions give the same image.
        """
        if self.haze == 0 and self.exposure == 1 and self.noise == 0:
            return bgr
        image = bgr.astype(np.float32)
        if self.haze:
            image = image * (1 - self.haze) + self.haze * np.float32(215)
        image *= np.float32(self.exposure)
        if self.noise:
            rng = np.random.default_rng([self.seed, 7])
            image += rng.standard_normal(image.shape, dtype=np.float32) * np.float32(self.noise)
        return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def colour_of_temperature(kelvin):
    """RGB (0..1, brightest channel 1) of a black body at ``kelvin`` (Tanner Helland's fit).

    Parameters
    ----------
    kelvin : float
        Colour temperature, 1000..40000 K.
    """
    kelvin = _checks.real_number("kelvin", kelvin, minimum=1000)
    t = kelvin / 100
    r = 255.0 if t <= 66 else 329.698727446 * (t - 60) ** -0.1332047592
    g = (
        99.4708025861 * math.log(t) - 161.1195681661
        if t <= 66
        else 288.1221695283 * (t - 60) ** -0.0755148492
    )
    b = (
        255.0
        if t >= 66
        else (0.0 if t <= 19 else 138.5177312231 * math.log(t - 10) - 305.0447927307)
    )
    rgb = np.clip([r, g, b], 0, 255) / 255
    return tuple(float(v) for v in rgb / rgb.max())


def _check_factors(factors):
    if isinstance(factors, str):
        factors = (factors,)
    try:
        factors = tuple(factors)
    except TypeError:
        raise TypeError(
            f"factors must be a sequence of names from FACTORS, got {factors!r}"
        ) from None
    unknown = [f for f in factors if f not in FACTORS]
    if unknown:
        raise ValueError(f"factors must be names from {FACTORS}, got unknown {unknown}")
    return factors


def draw(rng, factors=FACTORS, split="train", ball_present=True, chance=1.0):
    """Draw the conditions of one scene.

    Parameters
    ----------
    rng : numpy.random.Generator
        The source of randomness (seed it for a reproducible scene).
    factors : sequence of str
        Which of :data:`FACTORS` to randomise; the others keep the default world's value.
    split : str
        ``"train"`` draws everything except :data:`HELD_OUT`; ``"test"`` draws the held-out light
        colour always (when ``light_colour`` is on, whatever ``chance``) and the held-out floor
        half the time.
    ball_present : bool
        False puts the ball behind the robot, out of view.
    chance : float
        Probability, 0..1, that each factor of ``factors`` is randomised in this scene (else it
        keeps the default): 1 turns them all on at once, 0.5 mixes mild scenes with compound ones.

    Returns
    -------
    Conditions
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )
    factors = _check_factors(factors)
    chance = _checks.real_number("chance", chance, minimum=0.0, maximum=1.0)
    _checks.instance_of("ball_present", ball_present, (bool, np.bool_), "True or False")
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    test = split == "test"
    # Every value is drawn whether its factor is on or not, so switching one factor on or off
    # leaves the others' draws (and the placement) the same for the same seed.
    warm = HELD_OUT["colour_temperature"]
    temperature = rng.uniform(*warm) if test else rng.uniform(warm[1], _TEMPERATURE[1])
    intensity = float(np.exp(rng.uniform(math.log(0.1), math.log(1.6))))
    light = LIGHTS[rng.integers(len(LIGHTS))]
    haze = rng.uniform(0.1, 0.6)
    floors = [f for f in FLOORS if f != HELD_OUT["floor"]]
    floor = HELD_OUT["floor"] if test and rng.random() < 0.5 else floors[rng.integers(len(floors))]
    wall = list(WALLS)[rng.integers(len(WALLS))]
    shade = rng.uniform(0.45, 1.0)
    ball_rgb = (shade, shade * rng.uniform(0.03, 0.15), shade * rng.uniform(0.03, 0.12))
    names = list(DISTRACTOR_COLOURS)
    distractors = tuple(sorted(rng.choice(names, size=rng.integers(1, 4), replace=False)))
    occlusion = rng.uniform(0.2, 0.7)
    noise, exposure = rng.uniform(2, 12), float(np.exp(rng.uniform(math.log(0.5), math.log(2.2))))
    distance, bearing = rng.uniform(0.35, 2.4), rng.uniform(-math.radians(22), math.radians(22))
    seed = int(rng.integers(2**31))
    on = set(factors)
    if chance < 1:  # drawn last, so chance=1 leaves every value above as it always was
        on = {f for f in factors if rng.random() < chance}
        if test and "light_colour" in factors:
            on.add("light_colour")  # every test scene is under the held-out light
    default = Conditions()
    return Conditions(
        colour_temperature=float(temperature)
        if "light_colour" in on
        else default.colour_temperature,
        intensity=intensity if "intensity" in on else 1.0,
        light=str(light) if "light_direction" in on else "overhead",
        haze=float(haze) if "haze" in on else 0.0,
        floor=str(floor) if "materials" in on else default.floor,
        wall=str(wall) if "materials" in on else default.wall,
        ball_rgb=tuple(float(v) for v in ball_rgb) if "ball_shade" in on else _BALL_DEFAULT,
        distractors=tuple(str(d) for d in distractors) if "distractors" in on else (),
        occlusion=float(occlusion) if "occlusion" in on and ball_present else 0.0,
        noise=float(noise) if "camera" in on else 0.0,
        exposure=exposure if "camera" in on else 1.0,
        ball_present=bool(ball_present),
        ball_distance=float(distance),
        ball_bearing=float(bearing),
        seed=seed,
    )


_DEFAULTS = weakref.WeakKeyDictionary()


def _defaults(world):
    """The world's unrandomised model values, read once (the first randomisation changes them)."""
    if world not in _DEFAULTS:
        m = world.model
        _DEFAULTS[world] = {
            "light_pos": m.light_pos.copy(),
            "light_dir": m.light_dir.copy(),
            "light_type": m.light_type.copy(),
            "light_cutoff": m.light_cutoff.copy(),
            "light_exponent": m.light_exponent.copy(),
            "light_attenuation": m.light_attenuation.copy(),
            "mat_rgba": m.mat_rgba.copy(),
            "geom_rgba": m.geom_rgba.copy(),
        }
    return _DEFAULTS[world]


def apply(world, conditions):
    """Make ``world`` show ``conditions``: lights, materials, colours, ball and props placed.

    The robot keeps its pose; the ball and props are placed around it. Call it again (or
    ``world.reset()`` and then this) for the next scene: what is not in ``conditions`` is restored.
    """
    if not isinstance(conditions, Conditions):
        raise TypeError(f"conditions must be randomize.Conditions, got {type(conditions).__name__}")
    import mujoco  # the world has loaded it already, with the right OpenGL backend

    m, saved = world.model, _defaults(world)
    for key in (
        "light_pos",
        "light_dir",
        "light_type",
        "light_cutoff",
        "light_exponent",
        "light_attenuation",
        "mat_rgba",
        "geom_rgba",
    ):
        getattr(m, key)[:] = saved[key]
    c = conditions
    tint = np.array(colour_of_temperature(c.colour_temperature))
    world.set_lighting(1.0)
    sun = m.light("sun").id
    m.light_diffuse[sun] = np.clip(m.light_diffuse[sun] * tint * c.intensity, 0, 1)
    m.vis.headlight.ambient[:] = np.clip(m.vis.headlight.ambient * tint * c.intensity, 0, 1)
    m.vis.headlight.diffuse[:] = np.clip(m.vis.headlight.diffuse * tint * c.intensity, 0, 1)

    m.mat_rgba[m.material("floor").id, :3] = np.clip(FLOORS[c.floor], 0, 2)
    m.mat_rgba[m.material("wall").id, :3] = WALLS[c.wall]
    m.geom_rgba[world.ball_geom_id, :3] = c.ball_rgb
    for name, rgb in DISTRACTOR_COLOURS.items():
        m.geom_rgba[m.geom(name).id, :3] = rgb

    pose = world.robot_pose()
    rng = np.random.default_rng([c.seed, 1])
    if c.ball_present:
        angle = pose.yaw + c.ball_bearing
        ball = (
            pose.x + c.ball_distance * math.cos(angle),
            pose.y + c.ball_distance * math.sin(angle),
        )
    else:  # behind the robot: out of the 65-degree-wide view
        angle = pose.yaw + math.pi + c.ball_bearing
        ball = (pose.x + 0.6 * math.cos(angle), pose.y + 0.6 * math.sin(angle))
    world.place_ball(*ball)

    if c.light != "overhead":
        # The main light becomes a spot low at one side, or a low sun behind the ball facing the
        # camera; the headlight (the camera's own fill light) drops so the direction shows.
        m.vis.headlight.ambient[:] *= 0.4
        m.vis.headlight.diffuse[:] *= 0.2
        if c.light == "side_spot":
            side = pose.yaw + c.ball_bearing + rng.choice([-1, 1]) * math.pi / 2
            pos = np.array([ball[0] + 1.2 * math.cos(side), ball[1] + 1.2 * math.sin(side), 0.6])
            m.light_type[sun] = mujoco.mjtLightType.mjLIGHT_SPOT
            m.light_pos[sun] = pos
            direction = np.array([ball[0], ball[1], 0.04]) - pos
            m.light_dir[sun] = direction / np.linalg.norm(direction)
            m.light_cutoff[sun], m.light_exponent[sun] = 35.0, 10.0
            m.light_attenuation[sun] = (1, 0, 0)
            m.light_diffuse[sun] = np.clip(m.light_diffuse[sun] * 1.6, 0, 1)
        else:
            toward_robot = pose.yaw + c.ball_bearing + math.pi
            direction = np.array([math.cos(toward_robot), math.sin(toward_robot), -0.35])
            m.light_dir[sun] = direction / np.linalg.norm(direction)

    for name in ("orange_box", "magenta_box", "red_block", "occluder"):
        world.hide_prop(name)
    # Props stand at bearings 7+ degrees away from the ball's so they never cover it.
    free = [
        b
        for b in np.radians(np.arange(-24, 25, 6.0))
        if abs(b - c.ball_bearing) > math.radians(7) or not c.ball_present
    ]
    bearings = rng.choice(free, size=len(c.distractors), replace=False) if c.distractors else []
    for name, bearing in zip(c.distractors, bearings):
        distance = rng.uniform(0.5, 2.3)
        angle = pose.yaw + float(bearing)
        world.place_prop(
            name,
            pose.x + distance * math.cos(angle),
            pose.y + distance * math.sin(angle),
            yaw=rng.uniform(0, math.pi),
        )
    if c.occlusion > 0:
        # A thin panel 12 cm wide, 15 cm in front of the ball, shifted sideways so its edge
        # crosses the ball's width at the drawn fraction.
        bearing = pose.yaw + c.ball_bearing
        ahead = max(c.ball_distance - 0.15, 0.2)
        side = rng.choice([-1, 1])
        edge = (1 - 2 * c.occlusion) * _BALL_RADIUS * ahead / c.ball_distance
        offset = side * (edge + _OCCLUDER_HALF_WIDTH)
        normal = bearing + math.pi / 2
        world.place_prop(
            "occluder",
            pose.x + ahead * math.cos(bearing) + offset * math.cos(normal),
            pose.y + ahead * math.sin(bearing) + offset * math.sin(normal),
            yaw=bearing,
        )
    return conditions


def randomize(
    world, rng, factors=FACTORS, split="train", ball_present=True, chance=1.0, **overrides
):
    """Draw a scene's conditions (see :func:`draw`), override some, and apply them to ``world``.

    Parameters
    ----------
    world : sim.World
    rng : numpy.random.Generator
    factors, split, ball_present, chance
        As for :func:`draw`.
    **overrides
        Fields of :class:`Conditions` to set instead of drawing them, e.g. ``light="back_light"``.

    Returns
    -------
    Conditions
        What was applied; ``conditions.camera(world.render())`` gives the camera's image.
    """
    conditions = draw(rng, factors, split, ball_present, chance)
    if overrides:
        unknown = sorted(set(overrides) - set(Conditions.__dataclass_fields__))
        if unknown:
            raise ValueError(f"overrides must be Conditions fields, got unknown {unknown}")
        conditions = replace(conditions, **overrides)
    return apply(world, conditions)
