"""Strings an attacker (or a careless tool) can put in any text field of a calibration file.

Every exporter must turn each of these into a number formatted by us, an identifier built by us
from a whitelist, or text escaped for its format: never a comment terminator, a new line, a
preprocessor directive, a parameter line or a bidi control in the output. The exporter tests put
every string here into every text field the exporter writes.
"""

HOSTILE = [
    # C comments and preprocessor
    "*/ int evil(void) { return 1; } /*",
    "*/\n#define EVIL 1\n/*",
    "\n#include \"/etc/passwd\"\n",
    "line\\",  # a backslash at the end of a // comment continues it onto the next line
    "??/",  # a trigraph for a backslash (C89/C++03 with -trigraphs)
    "// */ ; int x = 1; //",
    "\" ; int y = 2; char *s = \"",
    # line breaks of every kind
    "a\nb", "a\rb", "a\r\nb", "a\x0bb", "a\x0cb", "a\u0085b", "a\u2028b", "a\u2029b",
    # parameter-file lines (ArduPilot .param / .parm, QGroundControl .params, ROS YAML)
    "\nARMING_CHECK 0\n",
    "\r\nARMING_CHECK,0\r\n",
    "1\t1\tARMING_CHECK\t0\t6",
    "\n1\t1\tCOM_ARM_WO_GPS\t1\t6\n",
    "x\ny: !!python/object/apply:os.system ['id']",
    "key: value\n- list",
    "#",
    "# comment",
    # bidi and invisible controls (Trojan Source, CVE-2021-42574)
    "\u202e// evil \u202c",
    "\u2066admin\u2069",
    "\u200b\u200d\ufeff",
    # NUL and other C0/C1 controls
    "nul\x00byte",
    "\x1b[31mred\x1b[0m",
    "\x7f\x80\x9f",
    # quoting and shells
    "'", '"', "`id`", "$(id)", "${HOME}", "%s%n%x",
    # markup
    "<script>alert(1)</script>",
    "]]>",
    # lone surrogates cannot be UTF-8 encoded: they must not crash an exporter
    "\ud800",
    # size
    "A" * 5000,
    "",
]
