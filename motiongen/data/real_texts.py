"""Texts for imported mocap clips, from their labels (action x style), through the corpus text machinery.

Three registers, as the scripted corpus uses: third-person sentences ("an elderly person walks forward"),
imperative commands ("wave your left hand, full of energy") and terse labels ("exhausted run"). A style is said as
a subject adjective, an adverbial phrase or a tag; "normal" is mostly left unsaid. `HELD_OUT_ACTIONS` and
`HELD_OUT_STYLES` are phrasings kept out of training (their content words occur in no training template, tested),
for evaluation only.
"""
from __future__ import annotations

import numpy as np

from motiongen.data.texts import FUNCTION_WORDS, SUBJECTS, _fill, _template_words

# action -> (third-person, imperative, terse) templates; {subj} {adv} {tag} are filled from the style.
ACTIONS: dict[str, tuple[list[str], list[str], list[str]]] = {
    "walk": (["{subj} walks forward {adv}", "{subj} walks straight ahead {adv}", "{subj} takes a walk forward {adv}",
              "{subj} strolls forward {adv}"],
             ["walk forward {adv}", "walk straight ahead {adv}", "take a few steps forward {adv}", "go forward {adv}"],
             ["{tag} walk", "walking forward, {tag}", "{tag} walking", "walk ({tag})"]),
    "walk-turn-left": (["{subj} walks and turns to the left {adv}", "{subj} walks forward, then turns left {adv}",
                        "{subj} makes a left turn while walking {adv}"],
                       ["walk and turn left {adv}", "walk forward and make a left turn {adv}",
                        "turn to the left while walking {adv}"],
                       ["{tag} walking turn, left", "walk, turn left ({tag})", "{tag} left turn while walking"]),
    "walk-turn-right": (["{subj} walks and turns to the right {adv}", "{subj} walks forward, then turns right {adv}",
                         "{subj} makes a right turn while walking {adv}"],
                        ["walk and turn right {adv}", "walk forward and make a right turn {adv}",
                         "turn to the right while walking {adv}"],
                        ["{tag} walking turn, right", "walk, turn right ({tag})", "{tag} right turn while walking"]),
    "walk-back": (["{subj} walks backward {adv}", "{subj} steps backwards {adv}", "{subj} walks back {adv}"],
                  ["walk backward {adv}", "walk backwards {adv}", "step back a few steps {adv}"],
                  ["{tag} backward walk", "walking backward, {tag}", "walk back ({tag})"]),
    "walk-left": (["{subj} walks to the left {adv}", "{subj} walks off toward the left {adv}",
                   "{subj} walks leftward {adv}"],
                  ["walk to the left {adv}", "walk toward your left {adv}", "go left {adv}"],
                  ["{tag} walk left", "walking left, {tag}", "walk to the left ({tag})"]),
    "walk-right": (["{subj} walks to the right {adv}", "{subj} walks off toward the right {adv}",
                    "{subj} walks rightward {adv}"],
                   ["walk to the right {adv}", "walk toward your right {adv}", "go right {adv}"],
                   ["{tag} walk right", "walking right, {tag}", "walk to the right ({tag})"]),
    "run": (["{subj} runs forward {adv}", "{subj} jogs ahead {adv}", "{subj} runs straight ahead {adv}"],
            ["run forward {adv}", "jog forward {adv}", "run ahead {adv}"],
            ["{tag} run", "running, {tag}", "{tag} jog"]),
    "dash": (["{subj} dashes forward {adv}", "{subj} sprints ahead {adv}", "{subj} bursts into a sprint {adv}"],
             ["dash forward {adv}", "sprint ahead {adv}", "run as fast as you can {adv}"],
             ["{tag} dash", "sprinting, {tag}", "{tag} sprint"]),
    "wave-left-hand": (["{subj} waves with the left hand {adv}", "{subj} waves their left hand {adv}",
                        "{subj} raises the left hand and waves {adv}"],
                       ["wave your left hand {adv}", "wave with the left hand {adv}", "say hello with your left hand {adv}"],
                       ["{tag} left-hand wave", "wave left hand ({tag})", "left hand wave, {tag}"]),
    "wave-right-hand": (["{subj} waves with the right hand {adv}", "{subj} waves their right hand {adv}",
                         "{subj} raises the right hand and waves {adv}"],
                        ["wave your right hand {adv}", "wave with the right hand {adv}",
                         "say hello with your right hand {adv}"],
                        ["{tag} right-hand wave", "wave right hand ({tag})", "right hand wave, {tag}"]),
    "wave-both-hands": (["{subj} waves with both hands {adv}", "{subj} waves both arms {adv}",
                         "{subj} raises both hands and waves {adv}"],
                        ["wave both hands {adv}", "wave with both arms {adv}", "give a two-handed wave {adv}"],
                        ["{tag} two-hand wave", "wave both hands ({tag})", "both hands wave, {tag}"]),
    "raise-up-left-hand": (["{subj} raises the left hand {adv}", "{subj} lifts their left arm up {adv}",
                            "{subj} puts the left hand up {adv}"],
                           ["raise your left hand {adv}", "lift the left arm up {adv}", "put your left hand up {adv}"],
                           ["{tag} left hand up", "raise left hand ({tag})", "left arm raise, {tag}"]),
    "raise-up-right-hand": (["{subj} raises the right hand {adv}", "{subj} lifts their right arm up {adv}",
                             "{subj} puts the right hand up {adv}"],
                            ["raise your right hand {adv}", "lift the right arm up {adv}",
                             "put your right hand up {adv}"],
                            ["{tag} right hand up", "raise right hand ({tag})", "right arm raise, {tag}"]),
    "raise-up-both-hands": (["{subj} raises both hands {adv}", "{subj} lifts both arms up {adv}",
                             "{subj} puts both hands up {adv}"],
                            ["raise both hands {adv}", "lift both arms up {adv}", "put both hands up {adv}"],
                            ["{tag} both hands up", "raise both hands ({tag})", "arms up, {tag}"]),
    "bow": (["{subj} bows {adv}", "{subj} bends forward in a bow {adv}", "{subj} takes a bow {adv}"],
            ["bow {adv}", "take a bow {adv}", "bend forward and bow {adv}"],
            ["{tag} bow", "bowing, {tag}", "bow ({tag})"]),
    "bye": (["{subj} waves bye {adv}", "{subj} waves a hand to say bye {adv}", "{subj} says bye with a wave {adv}"],
            ["wave bye {adv}", "say bye with a wave {adv}", "wave bye {adv}"],
            ["{tag} bye wave", "bye wave, {tag}", "waving bye ({tag})"]),
    "byebye": (["{subj} waves bye with both hands {adv}", "{subj} says bye-bye with both hands {adv}",
                "{subj} waves both hands to say bye {adv}"],
               ["wave bye with both hands {adv}", "say bye-bye with both hands {adv}",
                "wave both hands bye {adv}"],
               ["{tag} two-hand bye", "bye-bye wave, {tag}", "double bye wave ({tag})"]),
    "guide": (["{subj} points the way with an arm {adv}", "{subj} guides someone with a sweep of the hand {adv}",
               "{subj} shows the way with an open hand {adv}"],
              ["show the way with your hand {adv}", "guide someone with a sweep of your arm {adv}",
               "this way, please {adv}"],
              ["{tag} guiding sign", "show the way ({tag})", "guide sign, {tag}"]),
    "respond": (["{subj} responds with a hand sign {adv}", "{subj} reacts to someone calling {adv}",
                 "{subj} answers with a small hand sign {adv}"],
                ["respond with a hand sign {adv}", "react as if someone called you {adv}", "answer with a hand sign {adv}"],
                ["{tag} response sign", "responding ({tag})", "respond, {tag}"]),
    "call": (["{subj} calls someone over {adv}", "{subj} beckons someone to come {adv}", "{subj} calls out to someone {adv}"],
             ["call someone over {adv}", "beckon someone to come {adv}", "call out to someone {adv}"],
             ["{tag} calling sign", "calling ({tag})", "call someone, {tag}"]),
    "punch": (["{subj} throws punches {adv}", "{subj} punches forward {adv}", "{subj} punches the air {adv}"],
              ["throw a punch {adv}", "punch forward {adv}", "punch the air {adv}"],
              ["{tag} punch", "punching ({tag})", "punches, {tag}"]),
    "kick": (["{subj} kicks {adv}", "{subj} kicks forward with one leg {adv}", "{subj} throws a kick {adv}"],
             ["kick {adv}", "kick forward {adv}", "throw a kick {adv}"],
             ["{tag} kick", "kicking ({tag})", "kick, {tag}"]),
    "slash": (["{subj} slashes with an imaginary sword {adv}", "{subj} swings a sword {adv}",
               "{subj} makes sword slashes {adv}"],
              ["slash with a sword {adv}", "swing an imaginary sword {adv}", "make a sword slash {adv}"],
              ["{tag} sword slash", "slashing ({tag})", "sword swing, {tag}"]),
    "dance-long": (["{subj} dances {adv}", "{subj} performs a long dance {adv}", "{subj} dances to music {adv}"],
                   ["dance {adv}", "perform a dance {adv}", "dance to the music {adv}"],
                   ["{tag} dance", "dancing ({tag})", "long dance, {tag}"]),
    "dance-short": (["{subj} dances briefly {adv}", "{subj} does a short dance {adv}", "{subj} dances a few moves {adv}"],
                    ["do a short dance {adv}", "dance a little {adv}", "show a few dance moves {adv}"],
                    ["{tag} short dance", "dancing ({tag})", "dance moves, {tag}"]),
}
GENERIC = (["{subj} does a {action} motion {adv}", "{subj} performs {action} {adv}"],
           ["do {action} {adv}", "perform {action} {adv}"], ["{tag} {action}", "{action} ({tag})"])

# style -> (subject adjective, adverbial phrases, tags). Dataset-1 and dataset-2 names are both covered.
STYLES: dict[str, tuple[str, list[str], list[str]]] = {
    "normal": ("", ["", "", "normally", "in a normal way"], ["", "normal", "plain"]),
    "active": ("an energetic", ["energetically", "full of energy", "in a lively way"], ["energetic", "lively"]),
    "elderly": ("an elderly", ["like an elderly person", "like an old person", "in an elderly way"], ["elderly", "old"]),
    "old": ("an elderly", ["like an old person", "like an elderly person"], ["old", "elderly"]),
    "exhausted": ("an exhausted", ["exhaustedly", "as if exhausted", "completely tired out"], ["exhausted", "tired"]),
    "tired": ("a tired", ["tiredly", "as if tired", "wearily"], ["tired", "weary"]),
    "feminine": ("a feminine", ["in a feminine way", "femininely", "gracefully, in a feminine style"], ["feminine"]),
    "masculine": ("a masculine", ["in a masculine way", "with a masculine swagger"], ["masculine", "manly"]),
    "masculinity": ("a masculine", ["in a masculine way", "with a masculine swagger"], ["masculine", "manly"]),
    "youthful": ("a youthful", ["youthfully", "in a youthful way", "like a young person"], ["youthful", "young"]),
    "happy": ("a happy", ["happily", "cheerfully", "in a happy mood"], ["happy", "cheerful"]),
    "sad": ("a sad", ["sadly", "in a sad mood", "gloomily"], ["sad", "gloomy"]),
    "angry": ("an angry", ["angrily", "in an angry mood", "furiously"], ["angry", "furious"]),
    "proud": ("a proud", ["proudly", "with pride", "in a proud manner"], ["proud"]),
    "not-confident": ("an unconfident", ["without confidence", "timidly", "hesitantly"], ["timid", "unconfident"]),
    "childish": ("a childish", ["childishly", "like a child", "in a childish way"], ["childish", "childlike"]),
    "musical": ("a theatrical", ["like in a musical", "theatrically", "in a musical-theatre style"], ["theatrical", "musical"]),
    "giant": ("a giant", ["like a giant", "with heavy, giant steps", "like a huge person"], ["giant", "heavy"]),
    "chimpira": ("a thuggish", ["like a street thug", "with a thuggish swagger", "like a punk"], ["thuggish", "punk"]),
}
# Held out of training (evaluation only): other words for the styles and actions.
HELD_OUT_STYLES = {
    "active": "peppily", "elderly": "frailly", "old": "frailly", "exhausted": "utterly drained",
    "tired": "drowsily", "feminine": "in a ladylike fashion", "masculine": "in a macho fashion",
    "masculinity": "in a macho fashion", "youthful": "adolescently", "happy": "joyfully", "sad": "mournfully",
    "angry": "irately", "proud": "haughtily", "not-confident": "sheepishly", "childish": "babyishly",
    "musical": "operatically", "giant": "colossally", "chimpira": "in a hoodlum fashion", "normal": "",
}
HELD_OUT_ACTIONS = {
    "walk": "{subj} ambles onwards {adv}", "walk-turn-left": "{subj} veers leftwards mid-stride {adv}",
    "walk-turn-right": "{subj} veers rightwards mid-stride {adv}", "walk-back": "{subj} reverses rearward {adv}",
    "walk-left": "{subj} heads portward {adv}", "walk-right": "{subj} heads starboard {adv}",
    "run": "{subj} trots onward briskly {adv}", "dash": "{subj} bolts onward {adv}",
    "wave-left-hand": "{subj} flaps the left palm in greeting {adv}",
    "wave-right-hand": "{subj} flaps the right palm in greeting {adv}",
    "wave-both-hands": "{subj} flaps both palms in greeting {adv}",
    "raise-up-left-hand": "{subj} elevates the left palm skyward {adv}",
    "raise-up-right-hand": "{subj} elevates the right palm skyward {adv}",
    "raise-up-both-hands": "{subj} elevates both palms skyward {adv}", "bow": "{subj} curtsies deferentially {adv}",
    "bye": "{subj} signals farewell {adv}", "byebye": "{subj} signals farewell with twin palms {adv}",
    "guide": "{subj} ushers a visitor onward {adv}", "respond": "{subj} acknowledges a summons {adv}",
    "call": "{subj} summons a companion {adv}", "punch": "{subj} spars with a foe {adv}",
    "kick": "{subj} punts forcefully {adv}", "slash": "{subj} brandishes a katana {adv}",
    "dance-long": "{subj} grooves at length {adv}", "dance-short": "{subj} grooves momentarily {adv}",
}


def describe_real(action: str, style: str, rng: np.random.Generator, k: int = 6) -> list[str]:
    """k distinct training texts for a clip labelled (action, style): 3 third-person, 2 commands, 1 label."""
    third, imperative, terse = ACTIONS.get(action, GENERIC)
    _, advs, tags = STYLES.get(style, ("", [style.replace("-", " ")], [style.replace("-", " ")]))
    name = action.replace("-", " ").replace("_", " ")
    out: list[str] = []
    tries = 0
    while len(out) < k and tries < 60:
        tries += 1
        reg = (third, third, third, imperative, imperative, terse)[len(out) % 6]
        t = reg[int(rng.integers(len(reg)))]
        adj = STYLES.get(style, ("",))[0]
        if adj and "{subj}" in t and rng.random() < 0.5:  # "an elderly person walks forward": the style said once
            subj, adv = f"{adj} {rng.choice(['person', 'man', 'woman', 'robot', 'figure'])}", ""
        else:
            subj, adv = str(rng.choice(SUBJECTS)), str(rng.choice(advs))
        slots = {"subj": subj, "adv": adv, "tag": str(rng.choice(tags)), "action": name}
        text = _fill(t, slots, rng)
        if text and text not in out:
            out.append(text)
    return out


def held_out_real_text(action: str, style: str, rng: np.random.Generator) -> str:
    t = HELD_OUT_ACTIONS.get(action, "{subj} performs " + action.replace("-", " ") + " {adv}")
    return _fill(t, {"subj": str(rng.choice(SUBJECTS)), "adv": HELD_OUT_STYLES.get(style, "")})


def real_training_vocabulary() -> set[str]:
    vocab: set[str] = set()
    for regs in (*ACTIONS.values(), GENERIC):
        for reg in regs:
            for t in reg:
                vocab |= _template_words(t)
    for adj, advs, tags in STYLES.values():
        for w in [adj, *advs, *tags, "person", "man", "woman", "robot", "figure"]:
            vocab |= _template_words(w)
    return vocab


def real_held_out_content_words() -> set[str]:
    words: set[str] = set()
    for t in [*HELD_OUT_ACTIONS.values(), *HELD_OUT_STYLES.values()]:
        words |= _template_words(t)
    return words - FUNCTION_WORDS
