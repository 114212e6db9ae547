"""Natural-language descriptions of corpus clips, and the held-out paraphrase set.

Four registers per category, each with several templates and synonym slots: short third-person sentences ("a
person waves with the right hand twice"), HumanML3D-style captions that say which body part does what ("a person
lifts their right hand up to face level and waves it side to side"), imperative robot commands ("wave your right
hand") and terse labels ("right-hand wave"). `{a|b|c}` in a template picks one alternative; `{slot}` fills a
motion parameter (side, count, speed, distance, angle, direction). The side is said in several places ("wave your
left hand", "with the left hand, wave", "wave, left hand", "left hand: wave") and counts as words or digits
("three times", "3 times", "x3").

Compositions join their parts' descriptions the way people write sequences: "then", "and then", "after that",
"and", "finally", commas, a list "A, B and C", or "first A, then B". Every connector is chosen so that
`split_steps` (= `motiongen.lm.prompt.split_command`, below) splits the text back into its parts (a single-step
phrase such as "raise your hand and wave" is never produced at a part boundary).

`HELD_OUT` is a set of paraphrase templates that is never used for training: it is written with words that no
training template uses (`training_vocabulary`, tested), and `eval/paraphrase_check.py` measures how well a model
follows them on the test clips. `HELD_OUT_DEV` is a second such set, disjoint from it in content words, on which
inference options are chosen (val clips), so that the test set is never tuned on.
"""
from __future__ import annotations

import functools
import re

import numpy as np

NUMBER_WORDS = {1: "once", 2: "twice", 3: "three times", 4: "four times", 5: "five times", 6: "six times"}
COUNT_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight", 9: "nine", 10: "ten"}
SUBJECTS = ["a person", "someone", "the person", "a man", "a woman", "the robot", "a humanoid", "the figure", "a human",
            "the man", "the woman", "a guy", "person", "the character"]
# connectors between the parts of a composition (the last one before a final part may also be a FINAL one)
CONNECTORS = [" then ", " and then ", ", then ", ", after that ", ". after that, ", ", ", " and ", ", and then ",
              " then ", " after that "]
FINAL_CONNECTORS = [" and finally ", ", finally ", ", and finally ", " and ", ", and "]

def _both_sides(name: str, registers, sides=("left", "right")) -> dict:
    """A side-specific category written once with <side>: {name per side: its registers with <side> filled in}.
    Both sides get the same phrasings, so neither side's texts are richer than the other's."""
    return {name.replace("<side>", side): tuple([t.replace("<side>", side) for t in reg] for reg in registers)
            for side in sides}


# Per category: (third-person, caption, imperative, terse) template lists. Slots: {subj} {side} {other} {reps}
# {n} {speed} {dist} {angle} {dir} ... (see _slots). Empty slots are cleaned up afterwards.
T: dict[str, tuple[list[str], list[str], list[str], list[str]]] = {
    "stand": (
        ["{subj} stands still", "{subj} is standing in place without moving", "{subj} stands upright and waits",
         "{subj} {remains|stays} standing quietly", "{subj} holds a relaxed standing pose", "{subj} stays where they are",
         "{subj} {keeps|stays} still", "{subj} {rests|pauses} on the spot", "{subj} does nothing"],
        ["{subj} is standing with their arms {at their sides|hanging down} and does not move",
         "{subj} stands {still|idle} with both feet on the ground", "{subj} just stands there, not moving at all",
         "{subj} stands in one place and shifts their weight a little"],
        ["stand still", "stay standing", "hold still", "stand in place and wait", "don't move at all", "remain standing",
         "freeze in place", "keep still", "stay where you are", "just stand there", "wait"],
        ["standing", "idle stand", "stand still", "standing idle", "standing pose", "idle", "stand", "no motion"],
    ),
    **_both_sides("wave_<side>", (
        ["{subj} waves with the <side> hand {reps}", "{subj} raises the <side> hand and waves {speed}",
         "{subj} {speed} waves their <side> arm", "{subj} lifts the <side> arm and waves hello",
         "{subj} greets someone by waving the <side> hand", "{subj} waves hello with their <side> hand",
         "with the <side> hand, {subj} waves {reps}", "{subj} says hi with a <side>-handed wave"],
        ["{subj} lifts their <side> hand up to face level and waves it side to side",
         "{subj} raises their <side> arm and waves at someone {reps}",
         "{subj} holds up the <side> hand and {waves|moves} it back and forth to say hello"],
        ["wave your <side> hand", "wave with the <side> hand {reps}", "raise your <side> hand and wave",
         "say hello with your <side> hand", "give a {speed} wave with your <side> arm", "wave hi using your <side> hand",
         "with your <side> hand, wave", "<side> hand: wave {reps}", "wave at me with the <side> hand", "greet me, <side> hand"],
        ["<side>-hand wave", "wave <side> hand", "<side> arm wave", "waving, <side> hand", "<side> hand hello",
         "wave (<side> hand)", "hello wave, <side>"],
    ), sides=("right", "left")),
    "wave_both": (
        ["{subj} waves with both hands {reps}", "{subj} raises both arms and waves {speed}",
         "{subj} waves both arms above the shoulders", "{subj} enthusiastically waves with both hands",
         "{subj} lifts both hands and waves hello", "{subj} greets someone with both hands"],
        ["{subj} raises both hands above their head and waves them side to side",
         "{subj} holds both arms up and waves {excitedly|happily} {reps}"],
        ["wave both hands", "wave with both arms {reps}", "raise both hands and wave",
         "wave hello with both hands", "give a two-handed wave", "wave with two hands", "both hands: wave"],
        ["two-hand wave", "both hands wave", "double wave", "waving with both arms", "wave both arms",
         "two-handed hello"],
    ),
    **_both_sides("raise_<side>_arm", (
        ["{subj} raises the <side> arm {dir}", "{subj} {speed} lifts their <side> arm {dir}",
         "{subj} puts the <side> hand up {dir}", "{subj} lifts the <side> hand {dir} and lowers it again",
         "{subj} holds the <side> arm up {dir} for a moment", "{subj} sticks the <side> arm up {dir}"],
        ["{subj} raises their <side> arm {dir} and then brings it back down to their side",
         "{subj} lifts the <side> hand up {dir} as if asking a question, then lowers it",
         "{subj} {slowly|steadily} raises their <side> arm {dir} and holds it there"],
        ["raise your <side> arm {dir}", "lift the <side> arm {dir}", "put your <side> hand up {dir}",
         "<side> arm up {dir}, then down", "lift your <side> hand {dir}", "hold your <side> arm up {dir}",
         "with your <side> arm, reach up {dir} and hold", "hand up, the <side> one"],
        ["<side> arm raise", "raise <side> arm", "<side> arm up", "lift <side> arm", "<side> hand up", "arm up (<side>)"],
    ), sides=("right", "left")),
    "raise_both_arms": (
        ["{subj} raises both arms {dir}", "{subj} {speed} lifts both arms {dir}", "{subj} puts both hands up {dir}",
         "{subj} lifts both arms {dir} and brings them back down", "{subj} holds both arms up {dir}",
         "{subj} throws both hands up {dir}"],
        ["{subj} raises both of their arms {dir} and then lowers them back to their sides",
         "{subj} lifts their arms {dir} at the same time and holds them up"],
        ["raise both arms {dir}", "lift both your arms {dir}", "put both hands up {dir}", "arms up {dir}, then down",
         "hands up {dir}", "raise your arms {dir}", "lift both hands {dir}"],
        ["both arms up", "raise both arms", "arms raised", "double arm raise", "hands up", "arms up"],
    ),
    "clap": (
        ["{subj} claps their hands {reps}", "{subj} {speed} claps in front of the chest", "{subj} applauds {speed}",
         "{subj} brings both hands together and claps {reps}", "{subj} claps {n} times", "{subj} gives a round of applause"],
        ["{subj} brings their hands together in front of their chest and claps {reps}",
         "{subj} claps their hands together {a few times|several times|{reps}}"],
        ["clap your hands", "clap {reps}", "give a round of applause", "clap your hands {speed}",
         "bring your hands together and clap", "applaud", "clap {n_digit} times"],
        ["clapping", "hand clap", "clap hands", "applause", "clap x{n_digit}", "clap"],
    ),
    "point": (
        ["{subj} points {dir} with the {side} hand", "{subj} extends the {side} arm and points {dir}",
         "{subj} points {dir} using their {side} index finger", "{subj} lifts the {side} arm to point {dir}",
         "with the {side} arm, {subj} points {dir}", "{subj} shows the way {dir} with the {side} hand"],
        ["{subj} stretches out their {side} arm and points {dir} at something",
         "{subj} holds the {side} arm out straight, pointing {dir}"],
        ["point {dir} with your {side} hand", "point {dir} using the {side} arm", "show me {dir} with your {side} hand",
         "extend your {side} arm and point {dir}", "use your {side} hand to point {dir}", "{side} hand: point {dir}",
         "point {dir}, {side} hand"],
        ["{side}-hand point {dir}", "point {dir}", "{side} arm point", "pointing {dir}", "point, {side} hand"],
    ),
    "reach_forward": (
        ["{subj} reaches forward with {sidearm}", "{subj} stretches {sidearm} out in front",
         "{subj} {speed} extends {sidearm} forward", "{subj} leans in and reaches ahead with {sidearm}",
         "{subj} reaches out in front of the body", "{subj} reaches for something in front of them"],
        ["{subj} extends {sidearm} straight out in front as if to grab something",
         "{subj} leans forward a little and reaches out with {sidearm}"],
        ["reach forward with {sidearm_you}", "stretch {sidearm_you} forward", "reach out in front of you",
         "extend {sidearm_you} straight ahead", "reach ahead {speed}", "reach out for the cup in front of you"],
        ["forward reach", "reach forward", "reach ahead", "arm reach forward", "reaching out"],
    ),
    "reach_up": (
        ["{subj} reaches up high with {sidearm}", "{subj} stretches {sidearm} toward the ceiling",
         "{subj} {speed} reaches upward", "{subj} extends {sidearm} overhead as if grabbing something high",
         "{subj} reaches for something above the head", "{subj} reaches for a high shelf"],
        ["{subj} stretches {sidearm} up above their head to reach something on a high shelf",
         "{subj} reaches up as high as they can with {sidearm}"],
        ["reach up with {sidearm_you}", "stretch {sidearm_you} up high", "reach for the ceiling",
         "reach overhead", "grab something above your head", "try to touch the ceiling"],
        ["reach up", "upward reach", "overhead reach", "reaching high", "reach overhead"],
    ),
    "reach_down": (
        ["{subj} bends and reaches down with {sidearm}", "{subj} reaches toward the knees with {sidearm}",
         "{subj} {speed} reaches downward", "{subj} leans forward and reaches down low",
         "{subj} stretches {sidearm} down toward the floor", "{subj} bends over to touch the knees"],
        ["{subj} bends forward at the waist and reaches down toward their knees with {sidearm}",
         "{subj} leans over and lowers {sidearm} toward the floor"],
        ["reach down with {sidearm_you}", "bend and reach down", "reach toward your knees",
         "lean forward and reach down", "reach low", "touch your knees"],
        ["reach down", "downward reach", "low reach", "reaching down", "reach low"],
    ),
    "pick_up": (
        ["{subj} squats down and picks something up from the floor", "{subj} bends down to pick up an object",
         "{subj} crouches to grab an item from the ground and stands up", "{subj} picks up something off the ground",
         "{subj} {speed} lowers down, lifting an object to the chest", "{subj} fetches a box from the floor"],
        ["{subj} crouches down to pick up an object from the ground with both hands and stands back up",
         "{subj} bends their knees to lift something off the floor and holds it at their chest"],
        ["pick that up from the floor", "pick up the object on the ground", "crouch down and pick it up",
         "grab the thing on the floor", "bend down and lift the box", "pick up the box", "fetch that box"],
        ["pick up", "pick up from floor", "floor pickup", "lift object from ground", "grab from the floor"],
    ),
    "squat": (
        ["{subj} squats down {reps}", "{subj} does {n_squats}", "{subj} bends the knees and squats {speed}",
         "{subj} lowers into a {deep}squat and stands back up", "{subj} crouches down and rises {reps}",
         "{subj} drops into a {deep}squat"],
        ["{subj} bends their knees and lowers their body into a {deep}squat, then stands back up",
         "{subj} squats down with arms held out in front and comes back up {reps}"],
        ["squat", "do {n_squats}", "bend your knees and squat down", "squat down {speed} and come back up",
         "do a {deep}squat", "squat {n_digit} times", "crouch down and stand up {reps}", "get low"],
        ["squat", "squats x{n_digit}", "knee bend", "{deep}squat", "squatting", "squat down"],
    ),
    "bow": (
        ["{subj} bows forward", "{subj} bends at the waist in a bow", "{subj} {speed} bows politely",
         "{subj} bows and straightens up again", "{subj} leans the upper body forward in a bow", "{subj} takes a bow"],
        ["{subj} bends forward at the waist to bow and then stands up straight again",
         "{subj} bows to the audience, leaning the torso forward"],
        ["bow", "take a bow", "bow politely", "bend forward at the waist and bow", "bow {speed}", "bow to me"],
        ["bow", "polite bow", "forward bow", "bowing", "waist bow"],
    ),
    "bend_sideways": (
        ["{subj} bends the upper body to the {side}", "{subj} leans sideways to the {side}",
         "{subj} {speed} tilts the torso toward the {side}", "{subj} does a side bend to the {side}",
         "{subj} stretches by bending to the {side} side", "to the {side}, {subj} bends sideways"],
        ["{subj} leans their upper body over to the {side} side in a stretch",
         "{subj} tilts the torso to the {side} with the arms at the sides"],
        ["bend to the {side}", "lean your torso {side}", "do a side bend to the {side}", "tilt your body to the {side}",
         "stretch sideways to the {side}", "{side} side: bend"],
        ["side bend {side}", "{side} side bend", "lean {side}", "lateral bend, {side}", "bend sideways"],
    ),
    "twist_torso": (
        ["{subj} twists the torso from side to side", "{subj} rotates the upper body left and right {reps}",
         "{subj} {speed} turns the chest side to side", "{subj} twists at the waist",
         "{subj} swivels the torso back and forth"],
        ["{subj} keeps the feet planted and rotates their upper body from one side to the other",
         "{subj} twists their torso left and right with the arms bent"],
        ["twist your torso", "rotate your upper body left and right", "twist at the waist {reps}",
         "turn your chest side to side", "do some torso twists", "twist"],
        ["torso twist", "waist twist", "trunk rotation", "twisting", "upper body twist"],
    ),
    "punch": (
        ["{subj} throws {n} punches with {punch}", "{subj} punches forward {reps} with {punch}",
         "{subj} boxes, punching {speed} with {punch}", "{subj} jabs forward with {punch}",
         "{subj} raises the fists and punches {reps}", "{subj} {hits|strikes} the air with {punch}"],
        ["{subj} raises their fists like a boxer and punches forward with {punch}",
         "{subj} shadowboxes, throwing {n} punches straight ahead"],
        ["punch forward with {punch_you}", "throw {n} punches", "jab with {punch_you}", "box: punch {reps}",
         "punch {speed} with {punch_you}", "hit the air with {punch_you}", "punch {n_digit} times"],
        ["punch", "punches x{n_digit}", "{punch_terse} jab", "boxing punches", "forward punch"],
    ),
    "walk_forward": (
        ["{subj} walks forward {steps_desc}", "{subj} {speed} walks straight ahead", "{subj} takes {n} steps forward",
         "{subj} moves forward by walking {dist}", "{subj} strolls forward {dist}", "{subj} {advances|proceeds} forward {dist}"],
        ["{subj} walks forward in a straight line, swinging their arms {steps_desc}",
         "{subj} takes a few steps forward at a {normal|relaxed|steady} pace and stops"],
        ["walk forward", "take {n} steps forward", "walk straight ahead {dist}", "go forward {speed}",
         "walk ahead {steps_desc}", "move forward {dist}", "head forward", "take {n_digit} steps ahead"],
        ["walk forward", "forward walk", "walking ahead", "step forward x{n_digit}", "walk {dist}", "walk"],
    ),
    "walk_backward": (
        ["{subj} walks backward {steps_desc}", "{subj} {speed} steps backward", "{subj} takes {n} steps back",
         "{subj} backs up by walking backwards {dist}", "{subj} retreats backward {dist}", "{subj} backpedals {dist}"],
        ["{subj} walks backwards, facing forward the whole time {steps_desc}",
         "{subj} carefully takes {n} steps back without turning around"],
        ["walk backward", "take {n} steps back", "back up {dist}", "walk backwards {speed}", "step back {steps_desc}",
         "move backward {dist}", "go back {n_digit} steps"],
        ["walk backward", "backward walk", "walking back", "step back x{n_digit}", "back up"],
    ),
    **_both_sides("side_step_<side>", (
        ["{subj} side-steps to the <side>", "{subj} shuffles sideways to the <side> {steps_desc}",
         "{subj} {speed} steps to the <side> side", "{subj} moves <side> with side steps", "{subj} sidesteps <side> {dist}"],
        ["{subj} steps sideways to their <side>, bringing the feet together after each step",
         "{subj} shuffles to the <side> while facing forward"],
        ["step to the <side>", "side-step <side>", "shuffle to your <side>", "move sideways to the <side> {dist}",
         "take {n} side steps <side>", "to the <side>, step sideways"],
        ["side step <side>", "<side> shuffle", "sidestep <side>", "lateral step, <side>", "step <side>"],
    )),
    **_both_sides("turn_<side>", (
        ["{subj} turns {angle} degrees to the <side>", "{subj} turns <side> in place", "{subj} {speed} rotates to the <side>",
         "{subj} steps around to face <side>", "{subj} pivots <side> on the spot", "{subj} spins to the <side>"],
        ["{subj} turns their whole body to the <side> by stepping in place",
         "{subj} rotates about {angle} degrees to their <side> and stops"],
        ["turn <side>", "turn {angle} degrees <side>", "rotate to your <side>", "turn around to the <side>",
         "face <side> by turning in place", "to the <side>, turn"],
        ["turn <side>", "<side> turn", "rotate <side>", "turn {angle} <side>", "pivot <side>"],
    )),
    "march_in_place": (
        ["{subj} marches in place", "{subj} lifts the knees high, marching on the spot", "{subj} {speed} marches without moving forward",
         "{subj} steps in place {n} times", "{subj} jogs in place with high knees", "{subj} marks time"],
        ["{subj} marches on the spot, raising each knee up high in turn",
         "{subj} lifts one knee and then the other without going anywhere"],
        ["march in place", "march on the spot", "lift your knees and march", "step in place {n} times",
         "do high knees in place", "march"],
        ["march in place", "marching", "high knees", "on-the-spot march", "stepping in place"],
    ),
    "lunge": (
        ["{subj} lunges forward with the {side} leg", "{subj} steps forward into a lunge and returns",
         "{subj} does a forward lunge on the {side} leg", "{subj} takes a long step with the {side} foot and bends the knees",
         "{subj} performs a {side}-leg lunge"],
        ["{subj} steps forward with the {side} foot into a deep lunge and pushes back up",
         "{subj} takes a big step forward into a lunge and returns to standing"],
        ["lunge forward with your {side} leg", "do a lunge", "step into a {side} lunge", "lunge with the {side} foot",
         "take a lunge step forward", "{side} leg: lunge", "lunge"],
        ["lunge", "{side} lunge", "forward lunge", "lunging", "{side}-leg lunge"],
    ),
    "kick": (
        ["{subj} kicks forward with the {side} leg", "{subj} does a {high}kick with the {side} foot",
         "{subj} {speed} kicks the {side} foot out in front", "{subj} lifts the {side} leg and kicks",
         "{subj} kicks something with their {side} foot", "with the {side} foot, {subj} kicks"],
        ["{subj} swings their {side} leg forward in a kick and puts it back down",
         "{subj} kicks a ball in front of them with the {side} foot"],
        ["kick with your {side} leg", "kick forward", "do a {high}kick with the {side} foot", "kick the ball with your {side} foot",
         "kick {speed}", "{side} foot: kick", "kick"],
        ["kick", "{side} kick", "front kick", "{side}-foot kick", "kicking"],
    ),
    "balance_one_leg": (
        ["{subj} balances on the {side} leg", "{subj} stands on one leg, lifting the {lifted} foot",
         "{subj} lifts the {lifted} leg and holds the balance", "{subj} stands on the {side} foot for a while",
         "{subj} raises the {lifted} knee and balances"],
        ["{subj} lifts the {lifted} foot off the ground and balances on the {side} leg with the arms out",
         "{subj} holds a one-legged stand on the {side} foot"],
        ["stand on one leg", "balance on your {side} leg", "lift your {lifted} foot and balance",
         "hold a one-legged stand on the {side} foot", "stand on your {side} foot", "balance"],
        ["one-leg balance", "single-leg stand", "balance, {side} leg", "stand on one foot", "flamingo pose"],
    ),
    "jump_in_place": (
        ["{subj} jumps in place {reps}", "{subj} hops up and down {reps}", "{subj} jumps straight up",
         "{subj} bends the knees and jumps on the spot", "{subj} does {n} vertical jumps", "{subj} leaps up {reps}"],
        ["{subj} bends their knees and jumps up into the air, landing in the same place",
         "{subj} jumps up and down on the spot {reps}"],
        ["jump", "jump in place {reps}", "hop up and down", "do {n} jumps on the spot", "jump straight up",
         "jump {n_digit} times"],
        ["jump", "vertical jump", "jump in place", "hop", "jumps x{n_digit}"],
    ),
    "jump_forward": (
        ["{subj} jumps forward", "{subj} leaps forward {dist}", "{subj} hops forward with both feet {reps}",
         "{subj} does a broad jump", "{subj} jumps ahead and lands on both feet"],
        ["{subj} swings their arms and jumps forward with both feet, landing {dist} ahead",
         "{subj} crouches and leaps forward {dist}"],
        ["jump forward", "leap ahead", "hop forward {dist}", "do a long jump", "jump ahead {reps}"],
        ["forward jump", "broad jump", "leap forward", "jump ahead", "long jump"],
    ),
}

# More verbs and synonyms (second round), per category: (third-person, caption, imperative, terse) additions.
_MORE: dict[str, tuple[list[str], list[str], list[str], list[str]]] = {
    "stand": (["{subj} stands at ease", "{subj} is idle"], [], ["do nothing", "stand at ease", "be still"], []),
    **_both_sides("wave_<side>", (["{subj} waves to a friend with the <side> hand",
                                   "{subj} does a friendly wave with the <side> hand"], [],
                                  ["wave hello {reps}, <side> hand", "do a wave with your <side> hand",
                                   "shake your <side> hand in the air to say hi"], []), sides=("right", "left")),
    "wave_both": (["{subj} waves at a crowd with both hands"], [], ["wave to everyone with both hands"], []),
    **_both_sides("raise_<side>_arm", (["{subj} hoists the <side> arm {dir}"], [],
                                       ["stick your <side> arm up {dir}", "<side> hand in the air"], []),
                  sides=("right", "left")),
    "raise_both_arms": (["{subj} hoists both arms {dir}"], [], ["put your hands in the air", "reach both arms up {dir}"], []),
    "clap": (["{subj} claps along", "{subj} gives a clap {reps}"], [], ["give me a clap", "clap along {reps}"], []),
    "point": (["{subj} indicates a direction {dir} with the {side} hand"], [],
              ["aim your {side} hand {dir}", "point out {dir} with the {side} arm"], []),
    "reach_forward": (["{subj} reaches out to grab something"], [], ["try to reach the object in front of you"], []),
    "reach_up": (["{subj} reaches high up with {sidearm}"], [], ["reach toward the top shelf"], []),
    "reach_down": (["{subj} reaches for the floor with {sidearm}"], [], ["reach toward the ground"], []),
    "pick_up": (["{subj} collects an object from the floor", "{subj} scoops something up from the ground"], [],
                ["lift the box off the floor", "scoop that up"], []),
    "squat": (["{subj} does a knee bend", "{subj} sits down low and stands up again"], [],
              ["do a knee bend", "squat low {reps}"], []),
    "bow": (["{subj} bows deeply", "{subj} gives a bow"], [], ["give a bow", "bow your head and upper body"], []),
    "bend_sideways": (["{subj} leans over to the {side}"], [], ["lean to the {side} side"], []),
    "twist_torso": (["{subj} turns the upper body from side to side"], [], ["rotate your waist"], []),
    "punch": (["{subj} strikes forward with {punch}"], [], ["throw a jab", "do some boxing"], []),
    "walk_forward": (["{subj} walks ahead {dist}", "{subj} goes for a short walk forward"], [],
                     ["keep walking forward", "walk on {speed}"], []),
    "walk_backward": (["{subj} backs away {dist}", "{subj} moves back {dist}"], [], ["back away {dist}"], []),
    **_both_sides("side_step_<side>", (["{subj} shifts to the <side> with small steps"], [],
                                       ["slide to the <side>", "step sideways to the <side>"], [])),
    **_both_sides("turn_<side>", (["{subj} turns to face the <side>"], [], ["spin <side>", "turn to your <side>"], [])),
    "march_in_place": (["{subj} steps up and down in place"], [], ["march without moving"], []),
    "lunge": (["{subj} lunges ahead on the {side} leg"], [], ["do a {side} leg lunge", "step forward and lower into a lunge"], []),
    "kick": (["{subj} kicks out with the {side} leg"], [], ["kick something in front of you"], []),
    "balance_one_leg": (["{subj} stands on the {side} leg only"], [], ["balance on one foot", "lift one leg and hold"], []),
    "jump_in_place": (["{subj} springs up {reps}"], [], ["do a jump", "leap up"], []),
    "jump_forward": (["{subj} leaps ahead {dist}", "{subj} hops ahead"], [], ["jump a little forward"], []),
}
for _c, _add in _MORE.items():
    for _reg, _extra in zip(T[_c], _add):
        _reg.extend(_extra)

# Curved walks and walking turns (issue 27), written once with <side> for both sides. No template joins two verbs
# with "and" or splits at a comma (a comma only before an -ing phrase), so `split_steps` reads each as one step
# and `single_step_pairs` -- and with it how every older text splits -- stays as it was.
_CURVED: dict[str, tuple[list[str], list[str], list[str], list[str]]] = {
    "walk_curve": (
        ["{subj} walks in a curve to the <side>", "{subj} walks along a curved path to the <side> {speed}",
         "{subj} walks a {arc} circle to the <side>", "{subj} curves to the <side> while walking",
         "{subj} follows a curved path, bending to the <side>", "{subj} walks on an arc toward the <side>"],
        ["{subj} walks forward while gradually turning to the <side>, tracing a {arc} circle",
         "{subj} walks along an arc that curves to their <side>"],
        ["walk in a curve to the <side>", "walk a {arc} circle to the <side>", "curve <side> while walking",
         "walk along an arc to your <side>", "follow a curved path to the <side>", "walk a curve to your <side> {speed}"],
        ["curved walk <side>", "<side> curve walk", "walk curving <side>", "{arc} circle <side>"],
    ),
    "walk_circle": (
        ["{subj} walks in a circle to the <side>", "{subj} walks a full circle to the <side>",
         "{subj} walks around in a small circle, turning <side>", "{subj} circles to the <side> on foot",
         "{subj} walks one lap of a circle to the <side>"],
        ["{subj} walks all the way around a small circle, turning to their <side> the whole time",
         "{subj} walks a complete loop to the <side>, ending where they started"],
        ["walk in a circle to the <side>", "walk a full circle to your <side>", "walk around in a circle, turning <side>",
         "circle to the <side>", "do a lap to the <side>", "walk a loop to the <side>"],
        ["circle walk <side>", "walk circle <side>", "<side> circle", "loop <side>"],
    ),
    "walk_turn": (
        ["{subj} turns <side> while walking", "{subj} takes a <side> turn while walking",
         "{subj} walks forward, turning <side> at a corner", "{subj} makes a <side> turn without stopping",
         "{subj} walks around a corner to the <side>", "{subj} turns {angle} degrees to the <side> while walking"],
        ["{subj} walks a few steps forward, turning {angle} degrees to the <side> without stopping",
         "{subj} walks straight ahead, rounding a corner to their <side> at a steady pace"],
        ["make a <side> turn while walking", "turn <side> while walking", "walk around the corner to the <side>",
         "take a <side> turn while walking", "walk forward, turning <side> as you go"],
        ["walking <side> turn", "<side> turn while walking", "walk-turn <side>", "corner <side>"],
    ),
}
for _base, _regs in _CURVED.items():
    T.update(_both_sides(f"{_base}_<side>", _regs))

# The held-out paraphrase set: one template per category, never used for training and written with words that
# no training template uses (apart from FUNCTION_WORDS). Slots: {side} ("left" / "right").
HELD_OUT: dict[str, str] = {
    "stand": "an individual lingers motionless",
    "wave_right": "signal goodbye with your right palm",
    "wave_left": "signal goodbye with your left palm",
    "wave_both": "signal goodbye with both palms",
    "raise_right_arm": "elevate your right forearm skyward",
    "raise_left_arm": "elevate your left forearm skyward",
    "raise_both_arms": "elevate both forearms skyward",
    "clap": "slap your palms repeatedly",
    "point": "gesture at a distant target",
    "reach_forward": "the android strains frontward with an outstretched limb",
    "reach_up": "attempt to grasp the sky",
    "reach_down": "stoop to brush your shins",
    "pick_up": "retrieve a dropped parcel",
    "squat": "descend onto your haunches and rebound",
    "bow": "the android dips respectfully",
    "bend_sideways": "sway your ribcage toward the {side}",
    "twist_torso": "gyrate your midsection",
    "punch": "pummel an invisible opponent",
    "walk_forward": "an individual ambles onward",
    "walk_backward": "tread in reverse",
    "side_step_left": "sidle to your left",
    "side_step_right": "sidle to your right",
    "turn_left": "revolve counterclockwise",
    "turn_right": "revolve clockwise",
    "march_in_place": "stomp rhythmically while stationary",
    "lunge": "sink into a fencer stance",
    "kick": "punt with your {side} boot",
    "balance_one_leg": "mimic a stork",
    "jump_in_place": "bounce repeatedly",
    "jump_forward": "vault across a puddle",
    "walk_curve_left": "meander on a sweeping route bearing left",
    "walk_curve_right": "meander on a sweeping route bearing right",
    "walk_circle_left": "perambulate an entire orbit to the left",
    "walk_circle_right": "perambulate an entire orbit to the right",
    "walk_turn_left": "veer left mid-promenade",
    "walk_turn_right": "veer right mid-promenade",
}
# A second held-out set, for choosing inference options (e.g. the text-bank snap of the LM's sampling) on val
# clips without touching the test set: the same rules, and no content word shared with HELD_OUT either.
HELD_OUT_DEV: dict[str, str] = {
    "stand": "rooted and unmoving, a statue",
    "wave_right": "salute farewell via your right mitt",
    "wave_left": "salute farewell via your left mitt",
    "wave_both": "salute farewell via both mitts",
    "raise_right_arm": "heave your right appendage heavenward",
    "raise_left_arm": "heave your left appendage heavenward",
    "raise_both_arms": "heave both appendages heavenward",
    "clap": "smack your mitts jointly for an ovation",
    "point": "designate yonder signpost",
    "reach_forward": "grope frontally for a cupboard",
    "reach_up": "clutch at the rafters",
    "reach_down": "skim your kneecaps and ankles",
    "pick_up": "gather a fallen satchel",
    "squat": "hunker and resurface",
    "bow": "genuflect with a salaam",
    "bend_sideways": "incline your flank toward the {side}",
    "twist_torso": "corkscrew your hips",
    "punch": "wallop an assailant",
    "walk_forward": "saunter frontally",
    "walk_backward": "backtrack rearward",
    "side_step_left": "scuttle crabwise to the left",
    "side_step_right": "scuttle crabwise to the right",
    "turn_left": "pirouette anticlockwise",
    "turn_right": "pirouette deasil",
    "march_in_place": "tramp and stamp sans budging",
    "lunge": "plunge into a thrusting stride",
    "kick": "soccer-whack with your {side} toe",
    "balance_one_leg": "perch akin to a heron",
    "jump_in_place": "pogo incessantly",
    "jump_forward": "hurdle a creek",
    "walk_curve_left": "trek a crescent curling left",
    "walk_curve_right": "trek a crescent curling right",
    "walk_circle_left": "trek a roundabout circuit fully to the left",
    "walk_circle_right": "trek a roundabout circuit fully to the right",
    "walk_turn_left": "swerve left amid a trek",
    "walk_turn_right": "swerve right amid a trek",
}
# Words the held-out set may share with training texts: articles, pronouns, prepositions, conjunctions and the side
# words (which side is a parameter of the motion, not a paraphrase).
FUNCTION_WORDS = frozenset("""a an the your their its his her my our at to toward towards onto into in on with by of
for from while and or both left right""".split())

_ALT_RE = re.compile(r"\{((?:[^{}|]|\{[a-z_]+\})*(?:\|(?:[^{}|]|\{[a-z_]+\})*)+)\}")


def _alternatives(template: str, rng: np.random.Generator) -> str:
    """`{a|b|c}` -> one of a, b, c (innermost first, so an alternative may hold a slot)."""
    while True:
        m = _ALT_RE.search(template)
        if m is None:
            return template
        opts = m.group(1).split("|")
        template = template[:m.start()] + opts[int(rng.integers(len(opts)))] + template[m.end():]


def expansions(template: str) -> list[str]:
    """Every way of choosing the `{a|b}` alternatives of a template (slots left as they are)."""
    m = _ALT_RE.search(template)
    if m is None:
        return [template]
    return [x for opt in m.group(1).split("|") for x in expansions(template[:m.start()] + opt + template[m.end():])]


def _fill(template: str, slots: dict, rng: np.random.Generator | None = None) -> str:
    if rng is not None:
        template = _alternatives(template, rng)
    text = template.format(**slots)
    text = re.sub(r"\s+", " ", text).strip()
    text = re.sub(r"\s+([,.:)])", r"\1", text)
    text = re.sub(r"\(\s*\)", "", text).strip()
    return text.strip(" ,:")


def _count(n: int, rng: np.random.Generator) -> str:
    """A repetition count as people write it: "twice", "two times", "2 times"."""
    forms = [NUMBER_WORDS.get(n, f"{n} times"), f"{n} times" if n > 1 else "once"]
    if n in COUNT_WORDS and n > 2:
        forms.append(f"{COUNT_WORDS[n]} times")
    if n == 2:
        forms.append("two times")
    return str(forms[int(rng.integers(len(forms)))])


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
    n_word = COUNT_WORDS.get(n, str(n))
    deep = "deep " if params.get("deep") else ""
    return {
        "subj": rng.choice(SUBJECTS),
        "side": side if side in ("left", "right") else "right",
        "lifted": params.get("lifted", "left"),
        "reps": _count(reps, rng),
        "n": n_word,
        "n_digit": str(n),
        "n_squats": f"{n_word} {deep}squat" + ("s" if n != 1 else "") if n != 1 else f"one {deep}squat",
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
        "deep": deep,
        "high": "high " if params.get("high") else "",
        "arc": params.get("arc", "quarter"),
    }


def describe(category: str, params: dict, rng: np.random.Generator, k: int = 6) -> list[str]:
    """k distinct descriptions of one motion, mixing the four registers (2 third-person sentences, 1 caption,
    2 commands, 1 label)."""
    third, caption, imperative, terse = T[category]
    pool = []
    for register, n_take in ((third, 2), (caption, 1), (imperative, 2), (terse, 1)):
        idx = rng.permutation(len(register))[:n_take]
        pool += [_fill(register[i], _slots(params, rng), rng) for i in idx]
    out = list(dict.fromkeys(pool))  # distinct, order kept
    # top up from the third-person register with fresh slot values if duplicates collapsed the pool
    tries = 0
    while len(out) < k and tries < 50:
        out = list(dict.fromkeys(out + [_fill(third[int(rng.integers(len(third)))], _slots(params, rng), rng)]))
        tries += 1
    return out[:max(k, 5)]


def _drop_subject(p: str) -> str:
    for s in sorted(SUBJECTS, key=len, reverse=True):
        if p.startswith(s + " "):
            return p[len(s) + 1:]
    return p


def describe_sequence(parts: list[tuple[str, dict]], rng: np.random.Generator, k: int = 6) -> list[str]:
    """Descriptions of a composition: each part's description joined by sequence connectors (see the module
    docstring); only connectors that `split_command` reads back as the same number of steps are used."""
    per_part = [describe(c, p, rng, k=k) for c, p in parts]
    out = []
    for j in range(k * 4):
        register = j % 3  # cycle registers so texts stay varied
        pieces = []
        for descs in per_part:
            pieces.append(descs[(j + int(rng.integers(len(descs)))) % len(descs)])
        # only the first part keeps a subject; later parts drop a leading subject
        pieces = [pieces[0]] + [_drop_subject(p) for p in pieces[1:]]
        text = None
        for _ in range(8):
            cand = pieces[0]
            if rng.random() < 0.1 and not any(cand.startswith(s + " ") for s in SUBJECTS):
                cand = "first " + cand
            last = len(pieces) - 1
            for m, p in enumerate(pieces[1:], 1):
                conns = FINAL_CONNECTORS + CONNECTORS if m == last and last >= 2 else CONNECTORS
                cand += str(conns[int(rng.integers(len(conns)))]) + p
            cand = _fill(cand, {})
            if len(split_steps(cand)) == len(pieces):
                text = cand
                break
        if text is None:  # e.g. "then" inside a part: fall back to the unambiguous sentence form
            text = _fill(". after that, ".join(pieces), {})
        out.append(text)
        out = list(dict.fromkeys(out))
        if len(out) >= k and register == 2:
            break
    return out[:k]


# ----------------------------------------------------------------------------------------- vocabulary checks
_WORD_RE = re.compile(r"[a-z]+")


def words_of(text: str) -> list[str]:
    """Lowercase alphabetic words of a text (hyphenated words split: "right-hand" -> right, hand)."""
    return _WORD_RE.findall(text.lower())


def stem(word: str) -> str:
    """A crude stem so that inflections count as the same word (greets / greeting / greet)."""
    for suf in ("ingly", "edly", "ing", "ed", "es", "ly", "s", "e"):
        if word.endswith(suf) and len(word) - len(suf) >= 3:
            return word[:-len(suf)]
    return word


def _template_words(template: str) -> set[str]:
    body = re.sub(r"\{[a-z_]+\}", " ", template)
    return set(words_of(body.replace("|", " ")))


def training_vocabulary() -> set[str]:
    """Every word any training text can contain: all template words (every alternative), slot fillers and
    composition connectors."""
    vocab: set[str] = set()
    for regs in T.values():
        for reg in regs:
            for t in reg:
                vocab |= _template_words(t)
    fillers = (SUBJECTS + list(NUMBER_WORDS.values()) + list(COUNT_WORDS.values()) + CONNECTORS + FINAL_CONNECTORS
               + ["first", "times", "slowly", "quickly", "about", "meters", "roughly", "m", "a short distance",
                  "a few meters", "for steps", "at a steady pace", "out to the side", "overhead", "up high",
                  "above the head", "forward", "to the side", "upward", "the left arm", "the right arm", "both arms",
                  "the arm", "your left arm", "your right arm", "your arm", "the left fist", "the right fist",
                  "alternating fists", "the fist", "your left fist", "your right fist", "both fists, alternating",
                  "your fist", "double", "deep", "high", "squat", "squats", "one", "degrees", "quarter", "half"])
    for f in fillers:
        vocab |= set(words_of(f))
    return vocab | set(CONNECTOR_WORDS)


def held_out_texts(category: str, rng: np.random.Generator | None = None, side: str | None = None,
                   dev: bool = False) -> str:
    """The held-out paraphrase of `category` (its {side}, if any, from `side` or drawn with `rng`); dev: from the
    choosing set HELD_OUT_DEV instead of the test set HELD_OUT."""
    side = side or (str(rng.choice(["left", "right"])) if rng is not None else "right")
    return _fill((HELD_OUT_DEV if dev else HELD_OUT)[category], {"side": side})


def held_out_content_words(dev: bool = False) -> set[str]:
    """The held-out set's words that must not occur in training texts (all but FUNCTION_WORDS); dev: HELD_OUT_DEV's."""
    return {w for t in (HELD_OUT_DEV if dev else HELD_OUT).values() for w in _template_words(t)} - FUNCTION_WORDS


# ----------------------------------------------------------------------------------------- command splitting
# Splitting a multi-step command into steps the way people write sequences (`split_steps`; the LM's
# motiongen.lm.prompt.split_command is this function). It lives beside the templates because it reads them: a
# single-step phrase with "and" is recognised from the corpus templates, and the corpus compositions are written
# only with connectors it reads back (describe_sequence). The rule is split_steps's docstring.
CONNECTOR_WORDS = ("then", "and", "after", "that", "afterwards", "finally", "lastly", "followed", "by", "next",
                   "first")
_CONNECTOR_RE = re.compile(
    r"\s*(?:(?:[,;]\s*|\.\s+|\s)(?:and then|and after that|and afterwards|and finally|and lastly|then finally|then|"
    r"after that|afterwards|finally|lastly|followed by)\b|[,;.]\s*next\b)[\s,]*|\.\s+|;\s*")
_LEAD_RE = re.compile(r"^(?:first of all|first|to start|to begin)\b[\s,]*")
_COMMA_RE = re.compile(r"\s*,\s*")
_AND_RE = re.compile(r"\s+and\s+")
_SIMULTANEOUS_RE = re.compile(r"\b(?:while|whilst|simultaneously|at the same time|as you|as they|as he|as she)\b")
# A piece after a sequence connector that only ends the previous step ("raise your arm, then down").
_CONTINUATIONS = {"down", "up", "again", "and down", "lower it", "lower it again", "down again", "back down",
                  "lower them", "the other"}
# How a step ends, after "and" or a sequence connector: "(then) stand back up", "(and) lower it again".
_ENDS = (r"(?:stand|stands|standing|come|comes|coming|get|gets|getting|push|pushes|pushing)(?: back)? up\b|"
         r"(?:stand|stands) up straight\b|(?:straighten|straightens) up\b|"
         r"(?:lower|lowers|lowering|bring|brings|bringing|put|puts|putting) (?:it|them|the arms?|the hands?|their arms?"
         r"|your arms?)\b|(?:return|returns|returning) to (?:standing|the start|rest)\b|the other\b")
_AFTER_CONNECTOR_RE = re.compile(f"^(?:{_ENDS})")
# ... and, after "and" only, holding or stopping: "raise your arm and hold", "walk forward and stop"
_ENDING_RE = re.compile(f"^(?:{_ENDS}|(?:hold|holds|holding)(?: it| them| the balance| still| there| the pose)?"
                        r"(?: for a (?:moment|while|second))?$|(?:stop|stops|returns?|rises?)$)")
_SIDE_WORDS = {"left", "right", "both"}
_BODY_WORDS = {"hand", "hands", "arm", "arms", "leg", "legs", "foot", "feet", "fist", "fists", "side", "one", "only",
               "knee", "knees"}
_LONE_MODIFIERS = {"left", "right", "alternating", "standing", "slowly", "quickly", "again"}
# words after "and" that never start a motion of their own
_NOT_A_STEP = {"left", "right", "both", "up", "down", "back", "forth", "out", "in", "around", "over", "side", "sides",
               "forward", "forwards", "backward", "backwards", "again", "high", "low", "slowly", "quickly", "straight",
               "still", "together", "hello", "hi", "then", "one", "two", "three", "four", "five", "six", "seven",
               "eight", "nine", "ten", "twice", "once", "so", "other", "more"}
_LEADING_PHRASE = ("with ", "using ", "to the ", "toward ", "towards ", "while ", "whilst ", "on the ")
_SKIP = {"a", "an", "the", "person", "man", "woman", "robot", "humanoid", "figure", "someone", "somebody", "human",
         "guy", "character", "he", "she", "they", "it", "you", "please", "now", "first", "also", "just", "slowly",
         "quickly", "carefully", "gently", "then", "and", "to", "i", "we", "can", "will", "should", "must", "go"}


def normalize(text: str) -> str:
    return " ".join(str(text).lower().split())


def lemma(word: str) -> str:
    """A crude verb stem, the same for "raise", "raises", "raising" (only used to compare words)."""
    for suf in ("ing", "es", "s"):
        if word.endswith(suf) and len(word) - len(suf) >= 3:
            word = word[:-len(suf)]
            break
    return word[:-1] if word.endswith("e") and len(word) > 3 else word


def head(fragment: str) -> str:
    """The first content word of a clause (subjects, articles and fillers skipped), as a lemma."""
    for w in re.findall(r"[a-z']+", fragment):
        if w not in _SKIP:
            return lemma(w)
    return ""


@functools.lru_cache(maxsize=1)
def single_step_pairs() -> frozenset:
    """(head before "and", head after "and") of every "X and Y" inside a single-category corpus template: the
    verb pairs the corpus uses for one motion ("raise ... and wave", "bend ... and squat")."""
    pairs = set()
    for regs in T.values():
        for reg in regs:
            for t in reg:
                for body in expansions(re.sub(r"\{[a-z_]+\}", " ", t)):
                    for clause in re.split(r"\s*,\s*", body.lower()):
                        parts = _AND_RE.split(clause)
                        for a, b in zip(parts, parts[1:]):
                            ha, hb = head(a), head(b)
                            if ha and hb and hb not in {lemma(w) for w in _NOT_A_STEP}:
                                pairs.add((ha, hb))
    return frozenset(pairs)


def _and_joins(prev: str, nxt: str) -> bool:
    """Whether "prev and nxt" is one step (see rule 4)."""
    words = nxt.split()
    if not words or words[0] in _NOT_A_STEP or _ENDING_RE.match(nxt):
        return True
    last_clause = _AND_RE.split(prev)[-1]
    return (head(last_clause), head(nxt)) in single_step_pairs() or (head(prev), head(nxt)) in single_step_pairs()


def _split_and(fragment: str) -> list[str]:
    if _SIMULTANEOUS_RE.search(fragment):
        return [fragment]
    parts = _AND_RE.split(fragment)
    out = [parts[0]]
    for p in parts[1:]:
        if _and_joins(out[-1], p):
            out[-1] = f"{out[-1]} and {p}"
        else:
            out.append(p)
    return [p for p in out if p]


def _is_modifier(fragment: str) -> bool:
    """A comma fragment that qualifies the previous one instead of naming a new step (rule 3)."""
    words = fragment.split()
    if not words:
        return True
    if len(words) == 1:
        return words[0] in _LONE_MODIFIERS
    if words[0] in ("not", "without") or _SIMULTANEOUS_RE.match(fragment):
        return True
    content = [w for w in words if w not in {"the", "a", "your", "their", "with", "using"}]
    if len(words) <= 3 and content and all(w in _SIDE_WORDS or w in _BODY_WORDS for w in content) \
            and any(w in _SIDE_WORDS for w in content):
        return True
    return words[0].endswith("ing")  # "landing about 0.4 m ahead", "punching with the left fist"


def split_steps(command: str) -> list[str]:
    """Split a command into steps. The rule, in order:

    1. Lowercase, collapse spaces; a leading "first" / "first of all" / "to start" / "to begin" is dropped.
    2. Sequence connectors always end a step: "then", "and then", "after that", "afterwards", "finally", "lastly",
       "followed by" (each with or without a comma before it), "next" after a comma, and sentence ends (". ") and ";".
       A piece after a connector that only says how the previous step ends joins it instead ("raise your arm, then
       down", "squat, then stand back up").
    3. Commas separate steps ("wave, squat, bow"), except a fragment that only qualifies a neighbour: a side or body
       part ("waving, left hand", "hand up, the right one"), an -ing phrase ("boxes, punching with the left fist"),
       "not ..." ("stands there, not moving"), a simultaneous phrase ("clap, while walking"). A fragment that is only a
       leading phrase ("with the left arm, point up"; "to the left, turn"; "while walking, clap") joins the next one.
    4. "and" separates steps ("wave and squat"; the list "wave, squat and bow"; "wave, squat, and bow") unless what
       follows it is not a new motion: a direction or side ("left and right", "up and down"), how the step ends
       ("and lower it", "and stand back up", "and hold"), or a pair of verbs that the corpus templates use for one
       motion ("raise your hand and wave", "bend your knees and squat", "crouch down and pick it up").
    5. Simultaneous phrasings stay one step: a fragment holding "while", "whilst", "as you", "at the same time" or
       "simultaneously" is never split at "and" ("walk and wave at the same time", "clap while walking"). The
       corpus has no simultaneous compositions, so such a step is generated as one text.
    """
    text = _LEAD_RE.sub("", normalize(command))
    steps: list[str] = []
    for k, chunk in enumerate(_CONNECTOR_RE.split(text)):
        chunk = _LEAD_RE.sub("", chunk.strip(" .,;"))
        frags = [f.strip(" .") for f in _COMMA_RE.split(chunk) if f.strip(" .")]
        if steps and k > 0 and frags and (frags[0] in _CONTINUATIONS or _AFTER_CONNECTOR_RE.match(frags[0])):
            steps[-1] = f"{steps[-1]}, then {frags.pop(0)}"
        merged: list[str] = []
        carry = ""
        for i, f in enumerate(frags):
            if f.startswith("and "):
                f = f[4:]
                if merged and _and_joins(merged[-1], f):
                    merged[-1] = f"{merged[-1]}, and {f}"
                    continue
            if carry:
                f, carry = f"{carry}, {f}", ""
            elif f.startswith(_LEADING_PHRASE) and i < len(frags) - 1:
                carry = f
                continue
            if merged and _is_modifier(f):
                merged[-1] = f"{merged[-1]}, {f}"
            else:
                merged.append(f)
        if carry:
            merged.append(carry)
        for m in merged:
            steps.extend(_split_and(m))
    return [s for s in steps if s]
