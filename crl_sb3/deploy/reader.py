"""An offline state reader: the patient's (relevance, emotion, confusion) from one utterance.

No network and no model download: emotion comes from VADER with a small dementia-care lexicon,
confusion from cue phrases, relevance from content words and their overlap with the session's
memory trigger. It is the offline backend's reader and a baseline for an LLM's reading; its
accuracy on a hand-labelled set is in ``tests/deploy/test_reader.py`` (and the docs).

The decisions, so that a clinician can check them against their own labels:

- **Relevance.** ``NR`` (no response) is an utterance with no content: silence, fillers
  ("...", "hmm", "mm", "uh"), bare acknowledgements or refusals ("okay", "yes", "no", "stop
  it"), "I don't know", bare confusion interjections ("huh?", "what?", "I don't understand")
  and bare reactions ("oh, nice", "ha ha"). ``RR`` is an utterance with a word of the trigger
  (its keywords or the content words of its description, plurals and near-spellings matched with
  rapidfuzz) or a word for the picture itself ("picture", "photo"). ``IR`` is anything else with
  content, including disorientation questions ("who are you?", "where am I?") -- they say
  something, just not about the picture.
- **Emotion.** VADER's compound score per clause (VADER's negation otherwise reaches across
  sentences: "I don't understand. I hate this." scores positive), with distress taking priority
  (a clause at or below ``neg_threshold``, or a distress word that is not negated, makes the
  turn ``Neg`` even when another clause is positive: "it's beautiful but it makes me sad").
  Confusion words and acknowledgements carry no valence here (confusion is its own dimension).
- **Confusion.** Any cue phrase: not understanding, not remembering / forgetting, "who are
  you", "where am I", "what is this", "what day is it", "huh", a bare "what?", repeated
  question marks, mistaking the robot for someone.

Known limits: sarcasm ("oh great, more ice") reads as positive; an off-topic sentence that
happens to use a trigger word ("can I have some water?") reads as relevant.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from rapidfuzz import fuzz, process
from vaderSentiment.vaderSentiment import SentimentIntensityAnalyzer

from crl_sb3.deploy.dialogue import Confusion, Emotion, Relevance, StateReading, Trigger


def _words(text: str) -> frozenset[str]:
    return frozenset(text.split())


# --- word lists ---------------------------------------------------------------------------

_STOPWORDS = _words(
    """a an the and or but so if then than of to in on at by for with from about into over under up down
    out off again once here there this that these those it its it's itself i i'm i've i'd i'll me my mine
    myself we we're we've us our ours you you're you've your yours he he's him his she she's her hers they
    they're them their what what's which who who's whom whose where where's when why how all any both each
    few more most other some such only own same too very just also still yet now is am are was were be been
    being have has had having do does did doing don't doesn't didn't can can't cannot could couldn't will
    won't would wouldn't shall should shouldn't may might must isn't aren't wasn't weren't not no nor never
    that's there's here's let's one ever really quite much many as because while until though although"""
)
#: common verbs that say nothing about a topic on their own ("I don't want to", "I think so")
_LIGHT_VERBS = _words(
    """know knew think thought want wanted mean meant say said tell told see saw look looks looking get got
    go going went come coming feel felt make makes made take took understand remember forget forgot
    forgotten tell guess suppose like try"""
)
#: fillers, acknowledgements, refusals and interjections: no content
_FILLERS = _words(
    """hmm hm hmm mm mmm mhm mm-hm uh um er erm ah aah oh ohh eh huh hah ha haha hahaha hehe heh ho wow
    oops okay ok yes yeah yep yup no nope nah sure fine well right alright sorry pardon please stop ugh
    hmph sigh sighs sighing tsk oh-oh uh-huh huh-uh gosh dear goodness thanks thank"""
)
#: words for the picture itself: talking about it is relevant whatever the trigger is
_PICTURE_WORDS = frozenset({"picture", "photo", "photograph", "image", "photos", "pictures"})

#: VADER valences (-4..4) changed for this setting
_LEXICON_UPDATES: dict[str, float] = {
    # acknowledgements and apologies are not emotions in a care conversation
    "okay": 0.0,
    "ok": 0.0,
    "yes": 0.0,
    "yeah": 0.0,
    "sure": 0.0,
    "sorry": 0.0,
    "please": 0.0,
    "play": 0.0,  # "I used to play the piano"
    # confusion is its own dimension: forgetting is not (necessarily) sadness
    "forget": 0.0,
    "forgot": 0.0,
    "forgotten": 0.0,
    "confused": 0.0,
    "confusing": 0.0,
    # dementia-care distress and comfort cues VADER lacks
    "sigh": -1.5,
    "sighs": -1.5,
    "hmph": -1.5,
    "nobody": -1.2,
    "seasick": -1.8,
    "homesick": -1.8,
    "frightening": -2.0,
    "frightens": -2.0,
    "afraid": -2.0,
    "crying": -2.2,
    "hehe": 1.5,
    "haha": 1.5,
}
#: words that make the turn Neg unless negated (distress outranks a positive clause)
_DISTRESS = _words(
    """sad sadness scared afraid frightened frightens frightening terrified upset upsets upsetting lonely alone
    hate hurt hurts hurting pain painful awful terrible horrible miserable cry crying cried tears worried
    worry anxious seasick stupid useless"""
)
_DISTRESS_PHRASES = (re.compile(r"\b(want|wanna|need) (to )?go home\b"), re.compile(r"\btake me home\b"))
_NEGATORS = frozenset({"not", "no", "never", "don't", "didn't", "isn't", "wasn't", "can't", "cannot", "nothing"})

#: disorientation questions: confused, and off-topic content even though every word is a stopword
_DISORIENTATION: tuple[re.Pattern[str], ...] = tuple(
    re.compile(p)
    for p in (
        r"\bwho are you\b",
        r"\bwhere (am i|are we|is (this|that|it|my|here)|was (i|it|that))\b",
        r"\bwhy am i here\b",
        r"\bwhat (day|time|year|month) is it\b",
        r"\bis it (monday|tuesday|wednesday|thursday|friday|saturday|sunday|christmas|my birthday)\b",
        r"\b(are you|is that|is this) (my|the) (doctor|nurse|mother|mum|mom|father|dad|husband|wife|son|"
        r"daughter|sister|brother|grandson|granddaughter)\b",
    )
)
#: confusion cues (matched on the normalised, lower-case text)
_CONFUSION_CUES: tuple[re.Pattern[str], ...] = (
    *(
        re.compile(p)
        for p in (
            r"\b(don't|do not|didn't|can't|cannot) (really )?(understand|get it|follow)\b",
            r"\b(don't|do not|can't|cannot|couldn't) (quite )?(remember|recall|tell)\b",
            r"\b(don't|do not) know (what|where|who|why|how|which|when|you)\b",
            r"\bi (forget|forgot|have forgotten|keep forgetting)\b|\bforgetting\b",
            r"\bwhat do you mean\b",
            r"\bwhat (is|'s) (this|that|it)\b",
            r"\bi('m| am) (so |very |a bit |all )?(confused|lost|muddled|mixed up)\b",
            r"\b(huh|eh|pardon)\b",
            r"(^|[\s.,!])what\s*[!?]*\?",  # a bare "what?"
            r"\?\s*\?",  # repeated question marks
        )
    ),
    *_DISORIENTATION,
)

_TOKEN = re.compile(r"[a-z]+(?:['-][a-z]+)*")
_CLAUSE_SPLIT = re.compile(r"[.!?;,:]+|\u2026|\s-\s")


#: contractions typed without the apostrophe ("i dont understand")
_BARE_CONTRACTIONS = re.compile(r"\b(don|doesn|didn|can|couldn|won|wouldn|isn|aren|wasn|weren|haven|hasn|shouldn)t\b")
_BARE_IM = re.compile(r"\bim\b")


def _normalise(text: str) -> str:
    text = text.lower().replace("\u2019", "'").replace("\u2018", "'").replace("`", "'")
    return _BARE_IM.sub("i'm", _BARE_CONTRACTIONS.sub(r"\1't", text))


def _variants(token: str) -> Iterable[str]:
    """The token and its naive singulars (no stemmer: "fishing" must not become "fish")."""
    yield token
    if len(token) > 3 and token.endswith("s") and not token.endswith("ss"):
        yield token[:-1]
        if token.endswith("es"):
            yield token[:-2]
        if token.endswith("ies"):
            yield token[:-3] + "y"


class OfflineStateReader:
    """Read the patient's state from an utterance, offline (see the module docstring).

    :param trigger: the session's memory trigger; its keywords and description define relevance.
    :param neg_threshold: a clause with VADER compound at or below this is negative.
    :param pos_threshold: a clause with compound at or above this is positive (when none is negative).
    :param fuzzy_cutoff: rapidfuzz ratio (0-100) at which a word counts as a trigger word.
    """

    def __init__(
        self,
        trigger: Trigger,
        *,
        neg_threshold: float = -0.2,
        pos_threshold: float = 0.2,
        fuzzy_cutoff: float = 85.0,
    ) -> None:
        self.trigger = trigger
        self.neg_threshold = float(neg_threshold)
        self.pos_threshold = float(pos_threshold)
        self.fuzzy_cutoff = float(fuzzy_cutoff)
        self._vader = SentimentIntensityAnalyzer()
        self._vader.lexicon.update(_LEXICON_UPDATES)  # an instance attribute: other analyzers are untouched
        vocab: set[str] = set()
        for phrase in (*trigger.keywords, trigger.title, trigger.description):
            for tok in _TOKEN.findall(_normalise(phrase)):
                if len(tok) >= 3 and tok not in _STOPWORDS and tok not in _LIGHT_VERBS and tok not in _FILLERS:
                    vocab.update(_variants(tok))
        self._vocab = frozenset(vocab)
        self._vocab_list = sorted(vocab)

    # -- dimensions ----------------------------------------------------------------------------
    def _emotion(self, text: str, tokens: list[str]) -> tuple[Emotion, dict[str, float]]:
        clauses = [c for c in _CLAUSE_SPLIT.split(text) if c.strip()]
        compounds = [float(self._vader.polarity_scores(c)["compound"]) for c in clauses] or [0.0]
        distress = 0
        for i, tok in enumerate(tokens):
            if tok in _DISTRESS and not any(t in _NEGATORS or t.endswith("n't") for t in tokens[max(0, i - 3) : i]):
                distress += 1
        distress += sum(bool(p.search(text)) for p in _DISTRESS_PHRASES)
        low, high = min(compounds), max(compounds)
        scores = {
            "compound": float(self._vader.polarity_scores(text)["compound"]),
            "clause_min": low,
            "clause_max": high,
            "distress": float(distress),
        }
        # distress first: missing a distressed patient costs more than missing a happy one
        if distress > 0 or low <= self.neg_threshold:
            return "Neg", scores
        if high >= self.pos_threshold:
            return "Pos", scores
        return "Neu", scores

    def _confusion(self, text: str) -> tuple[Confusion, dict[str, float]]:
        cues = sum(bool(p.search(text)) for p in _CONFUSION_CUES)
        return ("Yes" if cues else "No"), {"confusion_cues": float(cues)}

    def _relevance(self, text: str, tokens: list[str]) -> tuple[Relevance, dict[str, float]]:
        lexicon = self._vader.lexicon
        content = [
            t
            for t in tokens
            if t not in _STOPWORDS
            and t not in _LIGHT_VERBS
            and t not in _FILLERS
            # a bare reaction word ("lovely", "awful") is not content; "roses" and "knee" are
            and t not in lexicon
            and t not in _DISTRESS
        ]
        hits, best = 0, 0.0
        for tok in content:
            if tok in _PICTURE_WORDS or any(v in self._vocab for v in _variants(tok)):
                hits += 1
                best = 100.0
                continue
            if len(tok) >= 5 and self._vocab_list:  # short words only match exactly ("sea" vs "see")
                score = max((self._near_spelling(v) for v in _variants(tok)), default=0.0)
                if score:
                    hits += 1
                    best = max(best, score)
        # disorientation questions say something (off-topic) even though all their words are stopwords
        off_topic = any(p.search(text) for p in _DISORIENTATION)
        scores = {"content_words": float(len(content)), "trigger_hits": float(hits), "trigger_similarity": best / 100}
        if hits:
            return "RR", scores
        if content or off_topic:
            return "IR", scores
        return "NR", scores

    def _near_spelling(self, token: str) -> float:
        """The best rapidfuzz ratio of ``token`` to a trigger word spelled nearly alike, or 0.

        A typo rarely changes the first letter or the length by much; without these checks
        "action" would match "vacation" (ratio 86).
        """
        candidates = [w for w in self._vocab_list if w[0] == token[0] and abs(len(w) - len(token)) <= 2]
        match = process.extractOne(token, candidates, scorer=fuzz.ratio, score_cutoff=self.fuzzy_cutoff)
        return 0.0 if match is None else float(match[1])

    def read(self, utterance: str) -> StateReading:
        """The patient's state in ``utterance`` (patient text is data: it is only scored).

        :param utterance: what the patient said ("" for silence).
        """
        text = _normalise(utterance or "")
        tokens = _TOKEN.findall(text)
        relevance, rel_scores = self._relevance(text, tokens)
        emotion, emo_scores = self._emotion(text, tokens)
        confusion, conf_scores = self._confusion(text)
        return StateReading(relevance, emotion, confusion, {**rel_scores, **emo_scores, **conf_scores})
