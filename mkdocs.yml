# The guide: `make docs` builds it into site/ (mkdocs build --strict: a broken link, a
# missing page or an unknown anchor fails the build; tests/test_docs.py builds it too).
site_name: clickswarm
site_description: Teach a robot team collision avoidance from a human's clicks
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false             # no web fonts fetched from outside: the system's
  features:
    - navigation.sections
    - content.code.copy

extra_css:
  - extra.css

extra:
  generator: false        # no "made with" link out of the site

nav:
  - Home: index.md
  - Playing: play.md
  - Recording and replay: recording.md
  - Mining and experiments: mining.md
  - Real robots (ROS 2): ros2.md
  - Commands from a shell: commands.md
  - The tracker in a lab: tracker.md
  - Several hosts and security: hosts.md
  - How lockstep stays exact: lockstep.md
  - The design: design.md
  - Benchmarks: scale.md

# the script that draws the pictures lives beside them, but is no page of the site
exclude_docs: |
  make_pictures.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
