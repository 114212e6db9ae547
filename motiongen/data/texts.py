"""Natural-language descriptions of corpus clips.

Three registers per category, each with several templates and synonym slots: HumanML3D-like third-person
sentences ("a person waves with the right hand twice"), imperative robot commands ("wave your right hand") and
terse labels ("right-hand wave"). Compositions join their parts' descriptions with "then", "and then",
"after that" or commas.
"""
from __future__ import annotations

import re

import numpy as np

NUMBER_WORDS = {1: "once", 2: "twice", 3: "three times", 4: "four times", 5: "five times", 6: "six times"}
COUNT_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight", 9: "nine", 10: "ten"}
SUBJECTS = ["a person", "someone", "the person", "a man", "a woman", "the robot", "a humanoid", "the figure"]
CONNECTORS = [" then ", " and then ", ", then ", ", after that ", ". after that, ", ", "]

# Per category: (third-person, imperative, terse) template lists. Slots: {subj} {side} {other} {reps} {n}
# {speed} {dist} {angle} {dir}. {speed} is an adverb or empty; empty slots are cleaned up afterwards.
T: dict[str, tuple[list[str], list[str], list[str]]] = {
    "stand": (
        ["{subj} stands still", "{subj} is standing in place without moving", "{subj} stands upright and waits",
         "{subj} remains standing quietly", "{subj} holds a relaxed standing pose", "{subj} stays where they are, standing"],
        ["stand still", "stay standing", "hold still", "stand in place and wait", "don't move, just stand", "remain standing"],
        ["standing", "idle stand", "stand still", "standing idle", "standing pose"],
    ),
    "wave_right": (
        ["{subj} waves with the right hand {reps}", "{subj} raises the right hand and waves {speed}",
         "{subj} {speed} waves their right arm", "{subj} lifts the right arm and waves hello",
         "{subj} greets someone by waving the right hand", "{subj} waves hello with their right hand"],
        ["wave your right hand", "wave with the right hand {reps}", "raise your right hand and wave",
         "say hello with your right hand", "give a {speed} wave with your right arm", "wave hi using your right hand"],
        ["right-hand wave", "wave right hand", "right arm wave", "waving, right hand", "right hand hello"],
    ),
    "wave_left": (
        ["{subj} waves with the left hand {reps}", "{subj} raises the left hand and waves {speed}",
         "{subj} {speed} waves their left arm", "{subj} lifts the left arm and waves hello",
         "{subj} greets someone by waving the left hand", "{subj} waves hello with their left hand"],
        ["wave your left hand", "wave with the left hand {reps}", "raise your left hand and wave",
         "say hello with your left hand", "give a {speed} wave with your left arm", "wave hi using your left hand"],
        ["left-hand wave", "wave left hand", "left arm wave", "waving, left hand", "left hand hello"],
    ),
    "wave_both": (
        ["{subj} waves with both hands {reps}", "{subj} raises both arms and waves {speed}",
         "{subj} waves both arms above the shoulders", "{subj} enthusiastically waves with both hands",
         "{subj} lifts both hands and waves hello"],
        ["wave both hands", "wave with both arms {reps}", "raise both hands and wave",
         "wave hello with both hands", "give a two-handed wave"],
        ["two-hand wave", "both hands wave", "double wave", "waving with both arms", "wave both arms"],
    ),
    "raise_right_arm": (
        ["{subj} raises the right arm {dir}", "{subj} {speed} lifts their right arm {dir}",
         "{subj} puts the right hand up {dir}", "{subj} lifts the right hand {dir} and lowers it again",
         "{subj} holds the right arm up {dir} for a moment"],
        ["raise your right arm {dir}", "lift the right arm {dir}", "put your right hand up {dir}",
         "right arm up {dir}, then down", "lift your right hand {dir}"],
        ["right arm raise", "raise right arm", "right arm up", "lift right arm", "right hand up"],
    ),
    "raise_left_arm": (
        ["{subj} raises the left arm {dir}", "{subj} {speed} lifts their left arm {dir}",
         "{subj} puts the left hand up {dir}", "{subj} lifts the left hand {dir} and lowers it again",
         "{subj} holds the left arm up {dir} for a moment"],
        ["raise your left arm {dir}", "lift the left arm {dir}", "put your left hand up {dir}",
         "left arm up {dir}, then down", "lift your left hand {dir}"],
        ["left arm raise", "raise left arm", "left arm up", "lift left arm", "left hand up"],
    ),
    "raise_both_arms": (
        ["{subj} raises both arms {dir}", "{subj} {speed} lifts both arms {dir}", "{subj} puts both hands up {dir}",
         "{subj} lifts both arms {dir} and brings them back down", "{subj} holds both arms up {dir}"],
        ["raise both arms {dir}", "lift both your arms {dir}", "put both hands up {dir}", "arms up {dir}, then down",
         "hands up {dir}"],
        ["both arms up", "raise both arms", "arms raised", "double arm raise", "hands up"],
    ),
    "clap": (
        ["{subj} claps their hands {reps}", "{subj} {speed} claps in front of the chest", "{subj} applauds {speed}",
         "{subj} brings both hands together and claps {reps}", "{subj} claps {n} times"],
        ["clap your hands", "clap {reps}", "give a round of applause", "clap your hands {speed}",
         "bring your hands together and clap"],
        ["clapping", "hand clap", "clap hands", "applause", "clap x{n}"],
    ),
    "point": (
        ["{subj} points {dir} with the {side} hand", "{subj} extends the {side} arm and points {dir}",
         "{subj} points {dir} using their {side} index finger", "{subj} lifts the {side} arm to point {dir}",
         "with the {side} arm, {subj} points {dir}"],
        ["point {dir} with your {side} hand", "point {dir} using the {side} arm", "show me {dir} with your {side} hand",
         "extend your {side} arm and point {dir}", "use your {side} hand to point {dir}"],
        ["{side}-hand point {dir}", "point {dir}", "{side} arm point", "pointing {dir}", "point, {side} hand"],
    ),
    "reach_forward": (
        ["{subj} reaches forward with {sidearm}", "{subj} stretches {sidearm} out in front",
         "{subj} {speed} extends {sidearm} forward", "{subj} leans in and reaches ahead with {sidearm}",
         "{subj} reaches out in front of the body"],
        ["reach forward with {sidearm_you}", "stretch {sidearm_you} forward", "reach out in front of you",
         "extend {sidearm_you} straight ahead", "reach ahead {speed}"],
        ["forward reach", "reach forward", "reach ahead", "arm reach forward", "reaching out"],
    ),
    "reach_up": (
        ["{subj} reaches up high with {sidearm}", "{subj} stretches {sidearm} toward the ceiling",
         "{subj} {speed} reaches upward", "{subj} extends {sidearm} overhead as if grabbing something high",
         "{subj} reaches for something above the head"],
        ["reach up with {sidearm_you}", "stretch {sidearm_you} up high", "reach for the ceiling",
         "reach overhead", "grab something above your head"],
        ["reach up", "upward reach", "overhead reach", "reaching high", "reach overhead"],
    ),
    "reach_down": (
        ["{subj} bends and reaches down with {sidearm}", "{subj} reaches toward the knees with {sidearm}",
         "{subj} {speed} reaches downward", "{subj} leans forward and reaches down low",
         "{subj} stretches {sidearm} down toward the floor"],
        ["reach down with {sidearm_you}", "bend and reach down", "reach toward your knees",
         "lean forward and reach down", "reach low"],
        ["reach down", "downward reach", "low reach", "reaching down", "reach low"],
    ),
    "pick_up": (
        ["{subj} squats down and picks something up from the floor", "{subj} bends down to pick up an object",
         "{subj} crouches, grabs an item from the ground and stands up", "{subj} picks up something off the ground",
         "{subj} {speed} lowers down, lifts an object and holds it at the chest"],
        ["pick that up from the floor", "pick up the object on the ground", "crouch down and pick it up",
         "grab the thing on the floor", "bend down and lift the box"],
        ["pick up", "pick up from floor", "floor pickup", "lift object from ground", "grab from the floor"],
    ),
    "squat": (
        ["{subj} squats down {reps}", "{subj} does {n} {deep}squats", "{subj} bends the knees and squats {speed}",
         "{subj} lowers into a {deep}squat and stands back up", "{subj} crouches down and rises {reps}"],
        ["squat", "do {n} squats", "bend your knees and squat down", "squat down {speed} and come back up",
         "do a {deep}squat"],
        ["squat", "squats x{n}", "knee bend", "{deep}squat", "squatting"],
    ),
    "bow": (
        ["{subj} bows forward", "{subj} bends at the waist in a bow", "{subj} {speed} bows politely",
         "{subj} bows and straightens up again", "{subj} leans the upper body forward in a bow"],
        ["bow", "take a bow", "bow politely", "bend forward at the waist and bow", "bow {speed}"],
        ["bow", "polite bow", "forward bow", "bowing", "waist bow"],
    ),
    "bend_sideways": (
        ["{subj} bends the upper body to the {side}", "{subj} leans sideways to the {side}",
         "{subj} {speed} tilts the torso toward the {side}", "{subj} does a side bend to the {side}",
         "{subj} stretches by bending to the {side} side"],
        ["bend to the {side}", "lean your torso {side}", "do a side bend to the {side}", "tilt your body to the {side}",
         "stretch sideways to the {side}"],
        ["side bend {side}", "{side} side bend", "lean {side}", "lateral bend, {side}", "bend sideways"],
    ),
    "twist_torso": (
        ["{subj} twists the torso from side to side", "{subj} rotates the upper body left and right {reps}",
         "{subj} {speed} turns the chest side to side", "{subj} twists at the waist",
         "{subj} swivels the torso back and forth"],
        ["twist your torso", "rotate your upper body left and right", "twist at the waist {reps}",
         "turn your chest side to side", "do some torso twists"],
        ["torso twist", "waist twist", "trunk rotation", "twisting", "upper body twist"],
    ),
    "punch": (
        ["{subj} throws {n} punches with {punch}", "{subj} punches forward {reps} with {punch}",
         "{subj} boxes, punching {speed} with {punch}", "{subj} jabs forward with {punch}",
         "{subj} raises the fists and punches {reps}"],
        ["punch forward with {punch_you}", "throw {n} punches", "jab with {punch_you}", "box: punch {reps}",
         "punch {speed} with {punch_you}"],
        ["punch", "punches x{n}", "{punch_terse} jab", "boxing punches", "forward punch"],
    ),
    "walk_forward": (
        ["{subj} walks forward {steps_desc}", "{subj} {speed} walks straight ahead", "{subj} takes {n} steps forward",
         "{subj} moves forward by walking {dist}", "{subj} strolls forward {dist}"],
        ["walk forward", "take {n} steps forward", "walk straight ahead {dist}", "go forward {speed}",
         "walk ahead {steps_desc}"],
        ["walk forward", "forward walk", "walking ahead", "step forward x{n}", "walk {dist}"],
    ),
    "walk_backward": (
        ["{subj} walks backward {steps_desc}", "{subj} {speed} steps backward", "{subj} takes {n} steps back",
         "{subj} backs up by walking backwards {dist}", "{subj} retreats backward {dist}"],
        ["walk backward", "take {n} steps back", "back up {dist}", "walk backwards {speed}", "step back {steps_desc}"],
        ["walk backward", "backward walk", "walking back", "step back x{n}", "back up"],
    ),
    "side_step_left": (
        ["{subj} side-steps to the left", "{subj} shuffles sideways to the left {steps_desc}",
         "{subj} {speed} steps to the left side", "{subj} moves left with side steps", "{subj} sidesteps left {dist}"],
        ["step to the left", "side-step left", "shuffle to your left", "move sideways to the left {dist}",
         "take {n} side steps left"],
        ["side step left", "left shuffle", "sidestep left", "lateral step, left", "step left"],
    ),
    "side_step_right": (
        ["{subj} side-steps to the right", "{subj} shuffles sideways to the right {steps_desc}",
         "{subj} {speed} steps to the right side", "{subj} moves right with side steps", "{subj} sidesteps right {dist}"],
        ["step to the right", "side-step right", "shuffle to your right", "move sideways to the right {dist}",
         "take {n} side steps right"],
        ["side step right", "right shuffle", "sidestep right", "lateral step, right", "step right"],
    ),
    "turn_left": (
        ["{subj} turns {angle} degrees to the left", "{subj} turns left in place", "{subj} {speed} rotates to the left",
         "{subj} steps around to face left", "{subj} pivots left on the spot"],
        ["turn left", "turn {angle} degrees left", "rotate to your left", "turn around to the left",
         "face left by turning in place"],
        ["turn left", "left turn", "rotate left", "turn {angle} left", "pivot left"],
    ),
    "turn_right": (
        ["{subj} turns {angle} degrees to the right", "{subj} turns right in place", "{subj} {speed} rotates to the right",
         "{subj} steps around to face right", "{subj} pivots right on the spot"],
        ["turn right", "turn {angle} degrees right", "rotate to your right", "turn around to the right",
         "face right by turning in place"],
        ["turn right", "right turn", "rotate right", "turn {angle} right", "pivot right"],
    ),
    "march_in_place": (
        ["{subj} marches in place", "{subj} lifts the knees high, marching on the spot", "{subj} {speed} marches without moving forward",
         "{subj} steps in place {n} times", "{subj} jogs in place with high knees"],
        ["march in place", "march on the spot", "lift your knees and march", "step in place {n} times",
         "do high knees in place"],
        ["march in place", "marching", "high knees", "on-the-spot march", "stepping in place"],
    ),
    "lunge": (
        ["{subj} lunges forward with the {side} leg", "{subj} steps forward into a lunge and steps back",
         "{subj} does a forward lunge on the {side} leg", "{subj} takes a long step with the {side} foot and bends the knees",
         "{subj} performs a {side}-leg lunge"],
        ["lunge forward with your {side} leg", "do a lunge", "step into a {side} lunge", "lunge with the {side} foot",
         "take a lunge step forward"],
        ["lunge", "{side} lunge", "forward lunge", "lunging", "{side}-leg lunge"],
    ),
    "kick": (
        ["{subj} kicks forward with the {side} leg", "{subj} does a {high}kick with the {side} foot",
         "{subj} {speed} kicks the {side} foot out in front", "{subj} lifts the {side} leg and kicks",
         "{subj} kicks something with their {side} foot"],
        ["kick with your {side} leg", "kick forward", "do a {high}kick with the {side} foot", "kick the ball with your {side} foot",
         "kick {speed}"],
        ["kick", "{side} kick", "front kick", "{side}-foot kick", "kicking"],
    ),
    "balance_one_leg": (
        ["{subj} balances on the {side} leg", "{subj} stands on one leg, lifting the {lifted} foot",
         "{subj} lifts the {lifted} leg and holds the balance", "{subj} stands on the {side} foot for a while",
         "{subj} raises the {lifted} knee and balances"],
        ["stand on one leg", "balance on your {side} leg", "lift your {lifted} foot and balance",
         "hold a one-legged stand on the {side} foot", "stand on your {side} foot"],
        ["one-leg balance", "single-leg stand", "balance, {side} leg", "stand on one foot", "flamingo pose"],
    ),
    "jump_in_place": (
        ["{subj} jumps in place {reps}", "{subj} hops up and down {reps}", "{subj} jumps straight up",
         "{subj} bends the knees and jumps on the spot", "{subj} does {n} vertical jumps"],
        ["jump", "jump in place {reps}", "hop up and down", "do {n} jumps on the spot", "jump straight up"],
        ["jump", "vertical jump", "jump in place", "hop", "jumps x{n}"],
    ),
    "jump_forward": (
        ["{subj} jumps forward", "{subj} leaps forward {dist}", "{subj} hops forward with both feet {reps}",
         "{subj} does a broad jump", "{subj} jumps ahead and lands on both feet"],
        ["jump forward", "leap ahead", "hop forward {dist}", "do a long jump", "jump ahead {reps}"],
        ["forward jump", "broad jump", "leap forward", "jump ahead", "long jump"],
    ),
}


def _fill(template: str, slots: dict) -> str:
    text = template.format(**slots)
    text = re.sub(r"\s+", " ", text).strip()
    text = re.sub(r"\s+([,.])", r"\1", text)
    return text.strip(" ,")


def _slots(params: dict, rng: np.random.Generator) -> dict:
    side = params.get("side", "right")
    reps = int(params.get("reps", params.get("steps", 2)) or 2)
    n = int(params.get("steps", reps))
    dist = params.get("distance")
    sidearm = {"left": "the left arm", "right": "the right arm", "both": "both arms"}.get(side, "the arm")
    sidearm_you = {"left": "your left arm", "right": "your right arm", "both": "both arms"}.get(side, "your arm")
    punch = {"left": "the left fist", "right": "the right fist", "alternate": "alternating fists"}.get(side, "the fist")
    punch_you = {"left": "your left fist", "right": "your right fist", "alternate": "both fists, alternating"}.get(side, "your fist")
    direction = params.get("direction")
    if direction is None and "sideways" in params:
        direction = "out to the side" if params["sideways"] else rng.choice(["overhead", "up high", "above the head", ""])
    dist_txt = ""
    if dist:
        dist_txt = rng.choice([f"about {dist:.1f} meters", f"roughly {dist:.1f} m", "a short distance" if dist < 0.8 else "a few meters"])
    return {
        "subj": rng.choice(SUBJECTS),
        "side": side if side in ("left", "right") else "right",
        "lifted": params.get("lifted", "left"),
        "reps": NUMBER_WORDS.get(reps, f"{reps} times"),
        "n": COUNT_WORDS.get(n, str(n)),
        "speed": params.get("speed") or "",
        "dist": dist_txt,
        "steps_desc": rng.choice([f"for {COUNT_WORDS.get(n, n)} steps", "", "at a steady pace"]),
        "angle": params.get("angle", 90),
        "dir": {"forward": "forward", "sideways": "to the side", "up": "upward"}.get(direction, direction or ""),
        "sidearm": sidearm,
        "sidearm_you": sidearm_you,
        "punch": punch,
        "punch_you": punch_you,
        "punch_terse": {"left": "left", "right": "right"}.get(side, "double"),
        "deep": "deep " if params.get("deep") else "",
        "high": "high " if params.get("high") else "",
    }


def describe(category: str, params: dict, rng: np.random.Generator, k: int = 6) -> list[str]:
    """k distinct descriptions of one motion, mixing the three registers."""
    third, imperative, terse = T[category]
    pool = []
    for register, n_take in ((third, 3), (imperative, 2), (terse, 2)):
        idx = rng.permutation(len(register))[:n_take]
        pool += [_fill(register[i], _slots(params, rng)) for i in idx]
    out = list(dict.fromkeys(pool))  # distinct, order kept
    # top up from the third-person register with fresh slot values if duplicates collapsed the pool
    tries = 0
    while len(out) < k and tries < 50:
        out = list(dict.fromkeys(out + [_fill(third[int(rng.integers(len(third)))], _slots(params, rng))]))
        tries += 1
    return out[:max(k, 5)]


def describe_sequence(parts: list[tuple[str, dict]], rng: np.random.Generator, k: int = 6) -> list[str]:
    """Descriptions of a composition: each part's description joined by sequence connectors."""
    per_part = [describe(c, p, rng, k=k) for c, p in parts]
    out = []
    for j in range(k * 3):
        register = j % 3  # cycle registers so texts stay varied
        pieces = []
        for descs in per_part:
            pieces.append(descs[(j + int(rng.integers(len(descs)))) % len(descs)])
        # only the first part keeps a subject; later parts drop a leading subject
        text = pieces[0]
        for p in pieces[1:]:
            for s in SUBJECTS:
                if p.startswith(s + " "):
                    p = p[len(s) + 1:]
                    break
            text += str(rng.choice(CONNECTORS)) + p
        out.append(_fill(text, {}))
        out = list(dict.fromkeys(out))
        if len(out) >= k and register == 2:
            break
    return out[:k]
