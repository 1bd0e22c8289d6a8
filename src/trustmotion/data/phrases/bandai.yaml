# Phrase banks for captioning the Bandai Namco mocap corpus (and the extra sets).
# A caption is composed from a subject, an action phrase for the content and a style modifier,
# by one of the templates below. Everything is third person, present tense, as in HumanML3D.
# Placeholders: {subject} {action} {adverbial} {styled_subject}

templates:
  - "{subject} {action}{adverbial}."
  - "{styled_subject} {action}."
  - "{subject} {action}{adverbial}."
  - "{styled_subject} {action}{adverbial}."

subjects:
  - a person
  - someone
  - a man
  - a woman
  - the person
  - a figure
  - a character
  - an individual

contents:
  walk:
    - walks forward
    - walks straight ahead
    - walks forward at a steady pace
    - takes several steps forward
    - strolls forward
    - walks ahead in a straight line
    - moves forward on foot
    - paces forward
  walk-back:
    - walks backward
    - steps backward several times
    - walks backwards without turning around
    - moves backward step by step
    - retreats by walking backward
    - backs up slowly
  walk-left:
    - walks sideways to the left
    - steps to the left side
    - sidesteps toward the left
    - walks to the left without turning
    - moves sideways to the left
    - shuffles sideways to the left
  walk-right:
    - walks sideways to the right
    - steps to the right side
    - sidesteps toward the right
    - walks to the right without turning
    - moves sideways to the right
    - shuffles sideways to the right
  walk-turn-left:
    - walks forward and turns left
    - walks while turning to the left
    - walks in a curve to the left
    - walks ahead and then veers left
    - turns left while walking
    - walks and changes direction to the left
  walk-turn-right:
    - walks forward and turns right
    - walks while turning to the right
    - walks in a curve to the right
    - walks ahead and then veers right
    - turns right while walking
    - walks and changes direction to the right
  run:
    - runs forward
    - jogs forward
    - runs straight ahead
    - runs forward at a moderate pace
    - jogs ahead
    - runs in a straight line
    - moves forward at a run
  dash:
    - sprints forward
    - dashes forward at full speed
    - runs forward very fast
    - sprints ahead
    - bursts into a sprint forward
    - races forward
  bow:
    - bows
    - bows forward from the waist
    - takes a bow
    - bends forward in a bow
    - bows politely and straightens up
    - leans forward in a bow and stands back up
  bye:
    - waves goodbye
    - waves goodbye with one hand
    - says goodbye with a wave of the hand
    - raises a hand and waves farewell
    - waves a hand to say bye
  byebye:
    - waves goodbye repeatedly
    - waves goodbye several times
    - keeps waving goodbye
    - waves farewell again and again
    - waves bye bye with big gestures
  guide:
    - gestures to show the way
    - points the way with an arm
    - guides someone with a hand gesture
    - extends an arm to show the direction
    - motions with the hand to lead the way
  respond:
    - responds with a gesture
    - reacts and answers with a gesture
    - gestures in reply
    - answers someone with a movement of the arms
    - acknowledges someone with a gesture
  call:
    - calls out to someone
    - calls someone over with a gesture
    - beckons someone to come
    - gestures to call someone
    - calls for someone's attention
  punch:
    - punches forward
    - throws punches
    - punches with the fists
    - throws a series of punches
    - strikes forward with the fists
    - punches the air in front
  kick:
    - kicks forward
    - kicks with a leg
    - throws a kick
    - kicks out with the foot
    - delivers a kick
    - kicks high in front
  slash:
    - slashes with a sword
    - swings a blade in a slashing motion
    - makes slashing strikes with a sword
    - slashes diagonally with a blade
    - cuts through the air with a sword
  dance-long:
    - dances
    - performs a long dance
    - dances energetically
    - dances for a while
    - performs a dance routine
    - moves to the music in a long dance
  dance-short:
    - dances briefly
    - performs a short dance
    - does a short dance move
    - dances a little
    - performs a brief dance routine
  wave-both-hands:
    - waves both hands
    - waves with both hands
    - raises both arms and waves
    - waves both arms above the head
    - waves with both hands in the air
    - greets someone by waving both hands
  wave-left-hand:
    - waves the left hand
    - waves with the left hand
    - raises the left hand and waves
    - waves hello with the left hand
    - greets someone by waving the left hand
    - lifts the left arm and waves
  wave-right-hand:
    - waves the right hand
    - waves with the right hand
    - raises the right hand and waves
    - waves hello with the right hand
    - greets someone by waving the right hand
    - lifts the right arm and waves
  raise-up-both-hands:
    - raises both hands
    - raises both arms up
    - lifts both hands above the head
    - puts both hands up
    - raises both arms into the air
    - lifts both arms overhead
  raise-up-left-hand:
    - raises the left hand
    - raises the left arm up
    - lifts the left hand above the head
    - puts the left hand up
    - raises the left arm into the air
    - lifts the left arm overhead
  raise-up-right-hand:
    - raises the right hand
    - raises the right arm up
    - lifts the right hand above the head
    - puts the right hand up
    - raises the right arm into the air
    - lifts the right arm overhead

# Style modifiers: `adverbials` are appended to the action (leading comma or space included),
# `subjects` replace the plain subject. "normal" keeps most captions plain.
styles:
  normal:
    adverbials: ["", "", "", " calmly", " in a relaxed way", " casually"]
    subjects: [a person, someone, a man, a woman]
  happy:
    adverbials: [" happily", " joyfully", " in a cheerful way", ", looking happy", " with a happy bounce", " in a good mood"]
    subjects: [a happy person, a cheerful person, a joyful man, a cheerful woman]
  sad:
    adverbials: [" sadly", " in a sad way", ", looking downcast", " with drooping shoulders", " gloomily", " in a sorrowful manner"]
    subjects: [a sad person, a gloomy person, a sad man, an unhappy woman]
  angry:
    adverbials: [" angrily", " in an angry way", ", looking furious", " with tense, forceful movements", " in a rage", " irritably"]
    subjects: [an angry person, a furious person, an angry man, an irritated woman]
  proud:
    adverbials: [" proudly", " in a proud way", " with the chest puffed out", ", looking confident and proud", " with a proud posture", " haughtily"]
    subjects: [a proud person, a confident person, a proud man, a self-assured woman]
  not-confident:
    adverbials: [" timidly", " hesitantly", " without confidence", ", looking unsure", " shyly", " in an insecure way"]
    subjects: [a timid person, an unsure person, a shy man, a hesitant woman]
  masculinity:
    adverbials: [" in a masculine way", " with a manly swagger", " in a macho manner", ", moving in a masculine style", " with broad, masculine movements"]
    subjects: [a masculine person, a macho man, a manly figure, a person with a masculine style]
  masculine:
    adverbials: [" in a masculine way", " with a manly swagger", " in a macho manner", ", moving in a masculine style", " with broad, masculine movements"]
    subjects: [a masculine person, a macho man, a manly figure, a person with a masculine style]
  feminine:
    adverbials: [" in a feminine way", " gracefully", " in a feminine manner", ", moving in a feminine style", " with delicate, feminine movements"]
    subjects: [a feminine person, a graceful woman, a person with a feminine style, a ladylike figure]
  childish:
    adverbials: [" like a child", " in a childish way", " playfully", ", acting childish", " with childlike energy"]
    subjects: [a childish person, a playful person, someone acting like a kid, a person behaving like a child]
  youthful:
    adverbials: [" in a youthful way", " energetically", " with youthful energy", ", full of life", " with a spring in the step", " briskly"]
    subjects: [a young person, a youthful person, an energetic young man, a lively young woman]
  old:
    adverbials: [" like an old person", " slowly and stiffly", " in an elderly way", ", hunched over with age", " feebly"]
    subjects: [an old person, an elderly person, an old man, an elderly woman]
  elderly:
    adverbials: [" like an old person", " slowly and stiffly", " in an elderly way", ", hunched over with age", " feebly", " with a stooped posture"]
    subjects: [an old person, an elderly person, an old man, an elderly woman]
  tired:
    adverbials: [" tiredly", " in a tired way", ", looking worn out", " wearily", " sluggishly", " as if exhausted"]
    subjects: [a tired person, a weary person, a worn-out man, an exhausted woman]
  exhausted:
    adverbials: [" in an exhausted way", ", worn out", " wearily", ", completely exhausted", " sluggishly", " as if drained of energy"]
    subjects: [an exhausted person, a worn-out person, an exhausted man, a weary woman]
  active:
    adverbials: [" actively", " energetically", " in a lively way", " with a lot of energy", " vigorously", " briskly"]
    subjects: [an energetic person, a lively person, an active man, a vigorous woman]
  musical:
    adverbials: [" in a musical way", " rhythmically", " as if in a musical", " with theatrical flair", " to a rhythm", " in a showy, musical style"]
    subjects: [a theatrical person, a performer, a person acting in a musical, a showy dancer]
  giant:
    adverbials: [" like a giant", " heavily, like a giant", " with big, heavy movements", ", lumbering like a giant", " in a giant's heavy manner"]
    subjects: [a giant, a huge lumbering person, a person acting like a giant, a heavy giant]
  chimpira:
    adverbials: [" like a thug", " with a swaggering, thuggish attitude", " like a street punk", ", swaggering like a hoodlum", " in a delinquent's swagger"]
    subjects: [a thug, a street punk, a swaggering hoodlum, a delinquent]

# Content x style overrides: extra action phrases that already carry the style (used with plain subjects).
content_style:
  walk/tired: [trudges forward, drags their feet forward, plods ahead slowly]
  walk/exhausted: [trudges ahead, drags their feet forward, plods forward slowly]
  walk/happy: [skips forward happily, bounces along cheerfully]
  walk/sad: [shuffles forward sadly, walks forward with the head down]
  walk/angry: [stomps forward angrily, storms ahead]
  walk/proud: [struts forward proudly, marches ahead with the head held high]
  walk/old: [shuffles forward slowly, hobbles ahead]
  walk/elderly: [shuffles forward slowly, hobbles ahead]
  walk/youthful: [strides forward briskly, walks ahead with a bounce]
  walk/giant: [lumbers forward heavily, stomps ahead like a giant]
  walk/chimpira: [swaggers forward, struts ahead like a thug]
  run/exhausted: [jogs forward tiredly, runs forward slowly, out of breath]
  run/tired: [jogs forward tiredly, runs forward slowly, out of breath]
  run/happy: [runs forward happily, jogs ahead cheerfully]
