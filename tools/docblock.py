"""Writes a measured table into a markdown file between its marks
(`<!-- begin: TOOL ...` and `<!-- end: TOOL -->`), headed by the command,
the date, the commit and the machine. Shared by tools/results and tools/tip."""
import datetime
import os
import subprocess
import sys


def machine():
    info = open('/proc/cpuinfo').read()
    cpu = next((l.split(':', 1)[1].strip() for l in info.splitlines() if l.startswith('model name')),
               'unknown CPU')
    virt = ' under a hypervisor' if ' hypervisor' in info else ''
    return f"{os.cpu_count()} x {cpu}{virt}"


def write(doc_path, tool, lines, build='debug build'):
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'],
                            capture_output=True, text=True).stdout.strip()
    header = f"`{tool}`, {datetime.date.today().isoformat()}, commit {commit}, {machine()} ({build}):"
    block = '\n'.join([header, ''] + lines)
    doc = open(doc_path).read()
    i = doc.index(f'<!-- begin: {tool}')
    i = doc.index('\n', i) + 1
    j = doc.index(f'<!-- end: {tool} -->')
    open(doc_path, 'w').write(doc[:i] + block + '\n' + doc[j:])
    sys.stdout.write(block + '\n')
    sys.stdout.write(f'written into {doc_path}\n')
